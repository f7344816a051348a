// The stepping loop of run, resume and branch. Order inside a step never depends on what
// is written: the engine steps, then observers read it.
#include "tools/src/run_driver.hpp"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <memory>
#include <sstream>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/digest_text.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/source_version.hpp"
#include "engine/restitution.hpp"
#include "replay/event_stream.hpp"
#include "tools/src/run_command.hpp"
#include "tools/src/summary.hpp"
#include "tools/src/tracer_log.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

std::atomic<int> stop_signal{0};
extern "C" void on_stop_signal(int sig) { stop_signal = sig; }

// SIGINT and SIGTERM stop the loop at a step; the previous handlers come back when the loop
// ends, and also when it throws (a blow-up): inside Python (dragsim.run) Ctrl-C must work again.
class StopSignals {
 public:
  StopSignals() {
    stop_signal = 0;
    previous_int_ = std::signal(SIGINT, on_stop_signal);
    previous_term_ = std::signal(SIGTERM, on_stop_signal);
  }
  ~StopSignals() { restore(); }
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;
  void restore() {
    if (restored_) return;
    std::signal(SIGINT, previous_int_);
    std::signal(SIGTERM, previous_term_);
    restored_ = true;
  }

 private:
  void (*previous_int_)(int) = SIG_DFL;
  void (*previous_term_)(int) = SIG_DFL;
  bool restored_ = false;
};

// A state that has blown up: a non-finite value, an overlap over half a small grain, or a
// body moving more than a twentieth of a grain per step (energy growing without bound).
// Returns what went wrong, naming the step, the body and the likely cause; empty if fine.
std::string stability_problem(const Simulation& sim, double small_diameter, double contact_time) {
  const StateHealth health = sim.health(0.5 * small_diameter);
  const double dt = sim.model().dt;
  const bool too_fast = health.fastest_speed * dt > 0.05 * small_diameter;
  if (health.non_finite_body == StateHealth::kNone && !too_fast && !health.overlap_exceeded) return {};
  std::ostringstream msg;
  msg << "the state blew up at step " << sim.step_count() << ": body ";
  if (health.non_finite_body != StateHealth::kNone)
    msg << health.non_finite_body << " has a non-finite position or velocity. ";
  else if (too_fast)
    msg << health.fastest_body << " moves at " << health.fastest_speed
        << " d/tau, over a twentieth of a grain per step: the energy is growing without bound. ";
  else
    msg << health.overlap_body << " overlaps by " << health.largest_overlap << " d, over half a small grain. ";
  if (dt > contact_time / 50.0)
    msg << "Likely cause: dt too large for k_n and m: contact time is " << contact_time << ", dt is " << dt
        << " (keep dt below about contact time / 50)";
  else
    msg << "dt is small enough for k_n and m (contact time " << contact_time << ", dt " << dt
        << "), so the likely cause is a load too large for k_n: the tracer force F_ex = "
        << sim.model().tracer_force << " drives grains into each other faster than the springs can part them";
  return msg.str();
}

class Progress {
 public:
  Progress(long first, long total, bool enabled)
      : first_(first), total_(total), tty_(enabled && isatty(STDERR_FILENO)), enabled_(enabled),
        start_(Clock::now()), last_(start_) {}
  void update(long step, double v, double drag) {
    const auto now = Clock::now();
    const double since = std::chrono::duration<double>(now - last_).count();
    const int decile = static_cast<int>(10 * (step - first_) / std::max(total_ - first_, 1L));
    const bool print = tty_ ? since >= 0.5 : decile > last_decile_;
    if (!enabled_ || !print) return;
    last_ = now;
    last_decile_ = decile;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double rate = (step - first_) / std::max(elapsed, 1e-9);
    std::fprintf(stderr, "%sstep %ld/%ld (%3.0f%%)  %.0f steps/s  ETA %.0f s  V=%.4f  F_drag=%.4f%s",
                 tty_ ? "\r" : "", step, total_, 100.0 * step / total_, rate, (total_ - step) / rate, v, drag,
                 tty_ ? "   " : "\n");
  }
  void finish() {
    if (tty_) std::fprintf(stderr, "\n");
  }

 private:
  using Clock = std::chrono::steady_clock;
  long first_, total_;
  bool tty_, enabled_;
  Clock::time_point start_, last_;
  int last_decile_ = 0;
};

TracerRow tracer_row(const StepSample& s) {
  return {s.step, s.time, s.x, s.y, s.vx, s.vy, s.forces.tracer_contact_x, s.forces.tracer_contact_y, s.omega,
          s.grains_vx, s.forces.wall_x, s.forces.plate_x};
}

// Encoded contact events the stream buffers before it writes a frame between checkpoints.
constexpr std::size_t kEventFrameBytes = 256 * 1024;

// Everything the observers write, in one place, so the step loop stays short.
class Outputs {
 public:
  Outputs(Simulation& sim, const Scenario& scenario, const RunDirectory& dir, const RunRecord& record,
          const DriverOptions& options)
      : sim_(sim), dir_(dir), record_(record),
        // A fresh start keeps no old rows at all; a resume keeps those up to its checkpoint.
        tracer_(dir.tracer_csv(), options.fresh ? sim.step_count() - 1 : sim.step_count()),
        sample_every_(scenario.integer("output.sample_every")),
        checkpoint_every_(scenario.integer("output.checkpoint_every")),
        keep_(scenario.integer("output.keep_checkpoints")),
        digest_every_(scenario.integer("output.digest_every")),
        chain_every_(scenario.integer("output.force_chain_every")),
        scenario_text_(scenario.to_toml()), fingerprint_(build_fingerprint()),
        restored_start_(options.restored_start) {
    fs::create_directories(dir.checkpoints());
    if (scenario.boolean("output.events")) {
      sim_.list_contact_changes(true);  // wanted at every step: collected inside it
      fs::create_directories(dir.events().parent_path());
      try {
        events_ = std::make_unique<EventWriter>(dir.events().string(), fingerprint_,
                                                options.fresh ? 0 : options.events_offset,
                                                run_provenance(record, scenario_text_).dump());
      } catch (const EventStreamError& e) {
        throw RunFailure(e.what());
      }
    }
  }

  // Whether observe() after this step reads velocities, the digest or a snapshot (which
  // need the step's second half-kick done); contact changes and chains do not.
  bool reads_state_at(long step) const {
    return step % sample_every_ == 0 || (events_ && step % digest_every_ == 0) || step % checkpoint_every_ == 0;
  }

  // The steps an advance must end at: digests, checkpoints and force chains (which need
  // the step's forces, not its velocities). Samples are taken inside an advance.
  bool stops_at(long step) const {
    return (events_ && step % digest_every_ == 0) || step % checkpoint_every_ == 0 ||
           (events_ && chain_every_ > 0 && step % chain_every_ == 0);
  }

  // The contact events of each step of the last advance(), from its first (or, at the
  // start of a fresh run, every contact there is), each step's sample (taken inside the
  // advance) after its events, but the last step's: observe() writes that one. Written
  // before the stability check, so a run that blows up keeps the steps before it.
  void observe_steps(bool start, long first_step = 0) {
    const long step = sim_.step_count();
    if (!events_) {
      for (const StepSample& s : sim_.samples())
        if (s.step != step) write_sample(tracer_row(s));
      return;
    }
    auto add = [&](long at, bool split) {
      for (const ContactChange& c : changes_) {
        if (c.begin)
          events_->add(ContactBegin{at, c.first, c.second});
        else
          events_->add(ContactEnd{at, c.first, c.second});
        if (split && events_->buffered_bytes() >= kEventFrameBytes) write_event_frame();
      }
    };
    // A frame once kEventFrameBytes are buffered, at the end of a step, so that neither the
    // buffer nor the compressor's tables grow with the bodies or the checkpoint interval;
    // the checkpoint's flush syncs them all. The opening contacts (about 16 B per body,
    // followed at once by a checkpoint) are split inside their step.
    if (start) {
      sim_.current_contacts(changes_);
      add(step, true);
      std::vector<ContactChange>().swap(changes_);  // 12 B per contact, not needed again
      return;
    }
    const std::vector<StepSample>& samples = sim_.samples();
    std::size_t next_sample = 0;
    for (long at = first_step; at <= step; ++at) {
      sim_.contact_changes(at, changes_);
      add(at, false);
      if (events_->buffered_bytes() >= kEventFrameBytes) write_event_frame();
      if (at != step && next_sample < samples.size() && samples[next_sample].step == at)
        write_sample(tracer_row(samples[next_sample++]));
    }
  }

  // The samples of an advance that failed part-way: tracer.csv only, since the event stream
  // gets no contact changes of its steps.
  void write_failed_advance_samples() {
    for (const StepSample& s : sim_.samples()) tracer_.append(tracer_row(s));
    tracer_.sync();
  }

  // A line of tracer.csv, and its event.
  void write_sample(const TracerRow& row) {
    tracer_.append(row);
    if (events_)
      events_->add(TracerSampleEvent{row.step, row.time, row.x, row.y, row.vx, row.vy, row.fx_contact, row.fy_contact,
                                     row.omega});
  }

  // After observe_steps(): samples, digests, chains and checkpoints at the last step.
  void observe(bool start) {
    const long step = sim_.step_count();
    // A restored start has no force evaluation of its own (wall and plate forces, chains):
    // its first sample and frame come with its first step.
    const bool stepped = !(start && restored_start_);
    if (stepped && (step % sample_every_ == 0 || start)) write_sample(tracer_row(sim_.sample()));
    if (events_ && (step % digest_every_ == 0 || start)) events_->add(DigestEvent{step, sim_.state_digest()});
    if (events_ && stepped && chain_every_ > 0 && step % chain_every_ == 0) {
      sim_.force_chain(chain_);
      ForceChainFrame frame{step, {}, {}, {}, {}};
      for (const ChainContact& c : chain_) {
        frame.first.push_back(c.first);
        frame.second.push_back(c.second);
        frame.normal_force.push_back(c.normal_force);
        frame.tangential_force.push_back(c.tangential_force);
      }
      events_->add(frame);
    }
    if (start || step % checkpoint_every_ == 0) checkpoint();
  }

  void write_event_frame() {
    try {
      events_->flush(false);
    } catch (const EventStreamError& e) {
      throw RunFailure(e.what());
    }
  }

  // Flushes the samples and events, then writes a checkpoint that records the stream's
  // length, so a resume can cut both back to exactly this step.
  void checkpoint() {
    const long step = sim_.step_count();
    if (step == last_checkpoint_) return;
    tracer_.sync();
    CheckpointMeta meta;
    if (events_) {
      try {
        events_->flush();
      } catch (const EventStreamError& e) {
        throw RunFailure(e.what());
      }
      meta.events_offset = events_->offset();
    }
    const EngineState state = sim_.snapshot();
    meta.step = step;
    meta.state_digest = sim_.state_digest();
    meta.has_tracer = sim_.has_tracer();
    meta.scenario_toml = scenario_text_;
    meta.fingerprint = fingerprint_;
    nlohmann::ordered_json provenance = run_provenance(record_, scenario_text_);
    provenance["run_directory"] = fs::absolute(dir_.root()).string();
    provenance["target_step"] = record_.target_step;
    meta.provenance = provenance.dump();
    try {
      const std::uint64_t bytes = write_checkpoint(dir_.checkpoint(step).string(), state, meta);
      compression_ratio_ = static_cast<double>(raw_state_bytes(state)) / static_cast<double>(bytes);
    } catch (const CheckpointError& e) {
      throw RunFailure(e.what());
    }
    last_checkpoint_ = step;
    if (keep_ >= 2) {  // the oldest go; never this one
      auto all = dir_.list_checkpoints();
      for (std::size_t k = 0; k + keep_ < all.size(); ++k)
        if (all[k].first != step) fs::remove(all[k].second);
    }
  }

  long last_checkpoint() const { return last_checkpoint_; }
  double compression_ratio() const { return compression_ratio_; }
  void finish() {
    if (events_) events_->flush();
    tracer_.sync();
  }

 private:
  Simulation& sim_;
  const RunDirectory& dir_;
  const RunRecord& record_;
  TracerLog tracer_;
  std::unique_ptr<EventWriter> events_;
  long sample_every_, checkpoint_every_, keep_, digest_every_, chain_every_;
  std::string scenario_text_, fingerprint_;
  std::vector<ContactChange> changes_;
  std::vector<ChainContact> chain_;
  long last_checkpoint_ = -1;
  double compression_ratio_ = NAN;
  bool restored_start_;
};

}  // namespace

nlohmann::ordered_json run_provenance(const RunRecord& record, const std::string& scenario_toml) {
  nlohmann::ordered_json p;
  p["source_version"] = source_version();  // of the build writing the file
  p["run_source_version"] = record.source_version;
  p["scenario_xxh64"] = text_digest(scenario_toml);
  p["branched_from"] = record.branched_from;
  p["branched_at_step"] = record.branched_at_step;
  p["branched_digest"] = record.branched_digest;
  return p;
}

Logger::Logger(const fs::path& path) : path_(path) {}

void Logger::operator()(const std::string& line) {
  std::ofstream log(path_, std::ios::app);
  log << line << "\n";
  std::fprintf(stderr, "%s\n", line.c_str());
}

namespace {
int drive_run_logged(Simulation& sim, const Scenario& scenario, const RunDirectory& dir, const RunRecord& record,
                     const DriverOptions& options, Logger& say);
}  // namespace

// A failure is also written into the run's log.txt, so a run started by a sweep (whose
// output goes nowhere) still says why it stopped.
int drive_run(Simulation& sim, const Scenario& scenario, const RunDirectory& dir, const RunRecord& record,
              const DriverOptions& options, Logger& say) {
  try {
    return drive_run_logged(sim, scenario, dir, record, options, say);
  } catch (const std::exception& e) {
    std::ofstream(dir.log(), std::ios::app) << "run failed: " << e.what() << "\n";
    throw;
  }
}

namespace {
int drive_run_logged(Simulation& sim, const Scenario& scenario, const RunDirectory& dir, const RunRecord& record,
                     const DriverOptions& options, Logger& say) {
  const Model& model = sim.model();
  const long target = record.target_step;
  const double small_diameter = scenario.real("grains.small_diameter");
  const double small_mass = small_diameter * small_diameter;
  const double contact_time = contact_duration(model.normal_stiffness, model.normal_damping, 0.5 * small_mass);
  Outputs outputs(sim, scenario, dir, record, options);
  if (options.fresh) {
    outputs.observe_steps(true);
    outputs.observe(true);
  }

  StopSignals signals;
  const long first = sim.step_count();
  Progress progress(first, target, !options.quiet);
  const long sample_every = scenario.integer("output.sample_every");
  // O(N + pairs) once in 100 steps, by the thread team (engine/state_health.hpp): at 15k,
  // 0.12-0.14 ms on one thread and 0.09-0.10 ms on two (a slow host), under 1% of the steps.
  const long stability_every = 100;
  const long checkpoint_every = scenario.integer("output.checkpoint_every");
  double window_v = 0.0, window_f = 0.0;
  long window_n = 0;
  const auto loop_start = std::chrono::steady_clock::now();
  auto checks_stability = [&](long step) {
    return step % stability_every == 0 || step % checkpoint_every == 0 || step == target;
  };
  auto add_to_progress = [&](const StepSample& s) {
    window_v += -s.vx;
    window_f += s.forces.tracer_contact_x;
    if (++window_n >= 50) {
      progress.update(s.step, window_v / window_n, window_f / window_n);
      window_v = window_f = 0.0;
      window_n = 0;
    }
  };
  while (sim.step_count() < target && !stop_signal) {
    // The steps up to the next one that something but contact changes and samples is read
    // at run in one advance() (one start of the thread team), each leaving its second
    // half-kick to the next step's pass over the bodies (the same bits, one pass less), and
    // the samples taken inside it; the last one completes its kick only if something reads
    // velocities after it.
    const long first_step = sim.step_count() + 1;
    long last_step = first_step;
    while (last_step < target && !checks_stability(last_step) && !outputs.stops_at(last_step)) ++last_step;
    try {
      sim.advance(last_step - first_step + 1,
                  checks_stability(last_step) || outputs.reads_state_at(last_step) ? StepEnd::complete
                                                                                  : StepEnd::kick_pending,
                  sample_every);
    } catch (...) {
      // A step failed part-way (its list rebuild threw): its advance has no contact changes
      // to give, but the samples taken before it go to tracer.csv, as they did when each
      // sample ended an advance.
      outputs.write_failed_advance_samples();
      throw;
    }
    const long step = sim.step_count();
    outputs.observe_steps(false, first_step);
    // Checked before anything else is written, so a blown-up state never becomes a checkpoint.
    if (checks_stability(step)) {
      const std::string problem = stability_problem(sim, small_diameter, contact_time);
      if (!problem.empty())
        throw RunFailure(problem + ". Stopped without writing this state; the last checkpoint (step " +
                         std::to_string(outputs.last_checkpoint()) + ") is kept");
    }
    outputs.observe(false);
    for (const StepSample& s : sim.samples()) add_to_progress(s);  // the last step's too
  }
  sim.complete_kick();  // a signal may have stopped the loop after a kick_pending step
  const double loop_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - loop_start).count();
  progress.finish();
  // The stop handlers stay until the last checkpoint and the summary are written: a signal
  // that comes now only asks a finishing run to stop, and must not kill it mid-write.
  if (const std::string problem = stability_problem(sim, small_diameter, contact_time); !problem.empty())
    throw RunFailure(problem + ". Stopped without writing this state; the last checkpoint (step " +
                     std::to_string(outputs.last_checkpoint()) + ") is kept");
  outputs.checkpoint();  // the end of the run, or where the signal stopped it
  outputs.finish();
  const long done = sim.step_count() - first;

  LoopStats stats{done, loop_seconds, outputs.compression_ratio()};
  const std::string report = write_summary(sim, scenario, dir, record, stats);
  say(report);
  std::ostringstream m;
  m << std::setprecision(5) << "done: step " << sim.step_count() << " (" << done << " steps in " << loop_seconds
    << " s, " << (done ? loop_seconds * 1e9 / (static_cast<double>(done) * sim.bodies().size()) : 0.0)
    << " ns per particle-step), digest " << hex_digest(sim.state_digest());
  say(m.str());
  signals.restore();
  if (sim.step_count() < target) {  // the loop stopped for a signal
    say("interrupted by signal " + std::to_string(stop_signal.load()) + " at step " +
        std::to_string(sim.step_count()) + "; a checkpoint was written. Continue with: dragsim resume " +
        dir.root().string());
    return 1;
  }
  return 0;
}

}  // namespace

}  // namespace dragsim
