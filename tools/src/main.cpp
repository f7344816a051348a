// The `dragsim` command line. Exit codes: 0 success, 2 bad input or usage, 1 a failure
// while running (or an interrupted run, or an audit that found a divergence).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <thread>
#if defined(__SSE2__)
#include <xmmintrin.h>
#endif

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/scenario.hpp"
#include "checkpoint/source_version.hpp"
#include "engine/packing.hpp"
#include "replay/analyze.hpp"
#include "replay/audit.hpp"
#include "replay/chains.hpp"
#include "replay/contact_table.hpp"
#include "replay/event_stream.hpp"
#include "replay/fields.hpp"
#include "replay/inspect.hpp"
#include "replay/installation.hpp"
#include "replay/movie.hpp"
#include "replay/replay.hpp"
#include "replay/surface.hpp"
#include "replay/surface_profile.hpp"
#include "tools/src/drag_fit.hpp"
#include "tools/src/export.hpp"
#include "tools/src/run_command.hpp"
#include "tools/src/sweep.hpp"
#include "tools/src/yield_probe.hpp"

namespace {

// A whole number of at least `low`; CLI11's own range checks print their upper bound as a
// 300-digit double ("Value -5 not in range 0.000000 to 179769..."). CLI11 puts the option's
// name in front: "--steps: must be >= 0 (got -5)".
CLI::Validator at_least(long low) {
  return CLI::Validator(
      [low](std::string& text) -> std::string {
        std::size_t used = 0;
        long value = 0;
        try {
          value = std::stol(text, &used);
        } catch (const std::exception&) {
          used = 0;
        }
        if (used == 0 || used != text.size()) return "must be a whole number (got " + text + ")";
        if (value < low) return "must be >= " + std::to_string(low) + " (got " + text + ")";
        return "";
      },
      ">= " + std::to_string(low));
}

// OpenMP's spinning barriers collapse when threads outnumber cores; wait passively then.
// Set before the first parallel region; never changes results, only speed.
void choose_wait_policy(int threads) {
  if (std::getenv("OMP_WAIT_POLICY")) return;
  if (threads > static_cast<int>(std::thread::hardware_concurrency())) setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
}

// Flush-to-zero and denormals-are-zero change results (ARCHITECTURE.md P4); something
// loaded into the process (a library built with -ffast-math) may have set them. Clear
// them, and say so, before any state is computed.
void check_denormal_mode() {
#if defined(__SSE2__)
  constexpr unsigned kFlushToZero = 1u << 15, kDenormalsAreZero = 1u << 6;
  const unsigned csr = _mm_getcsr();
  if (csr & (kFlushToZero | kDenormalsAreZero)) {
    std::fprintf(stderr, "dragsim: warning: the FPU had flush-to-zero/denormals-are-zero set; clearing them so "
                         "that results stay bitwise reproducible\n");
    _mm_setcsr(csr & ~(kFlushToZero | kDenormalsAreZero));
  }
#endif
}

// The run directories and the replayed window [--from, --to] sampled --every steps, which
// fields, surface and analyze share. Returns the three options so a caller can require them.
struct WindowOptions {
  CLI::Option *dirs, *from, *to;
};
WindowOptions add_window(CLI::App* command, std::vector<std::string>& dirs, long& from, long& to, long& every) {
  WindowOptions w;
  w.dirs = command->add_option("dirs", dirs, "run directories (several: an ensemble of seeds)");
  w.from = command->add_option("--from", from, "first step of the window")->check(at_least(0));
  w.to = command->add_option("--to", to, "last step of the window")->check(at_least(0));
  command->add_option("--every", every, "steps between samples (default 100)")->check(at_least(1));
  return w;
}

}  // namespace

int main(int argc, char** argv) {
  check_denormal_mode();
  CLI::App app{"dragsim: a deterministic 2D DEM simulator of a disk dragged through granular matter"};
  app.require_subcommand(1);
  // Three lines: the release, the sources it was built from, the arithmetic it was built for.
  app.set_version_flag("--version", [] {
    return std::string("dragsim ") + DRAGSIM_VERSION + "\nsource: " + dragsim::source_version() +
           "\nbuild: " + dragsim::build_fingerprint();
  });

  dragsim::RunOptions run;
  CLI::App* run_cmd = app.add_subcommand("run", "run a scenario into a new output directory");
  run_cmd->add_option("scenario", run.scenario_path, "scenario TOML file, or the name of an installed one (demo)")->required();
  run_cmd->add_option("--out", run.out_dir, "output directory (must not exist unless --force)")->required();
  run_cmd->add_option("--steps", run.steps, "number of steps (overrides run.steps)")->check(at_least(0));
  run_cmd->add_option("--threads", run.threads, "threads; results are identical for any count")->check(at_least(1));
  run_cmd->add_option("--set", run.overrides, "override a key: section.key=value (repeatable)");
  run_cmd->add_option("--initial", run.initial_file,
                      "start from grains in FILE (LAMMPS data file, atom_style sphere, or CSV with x,y,diameter) "
                      "instead of a packing; grains overlapping the tracer are removed and counted");
  run_cmd->add_flag("--force", run.force, "replace an existing output directory");
  run_cmd->add_flag("--quiet", run.quiet, "no progress line");

  dragsim::ResumeOptions resume;
  CLI::App* resume_cmd = app.add_subcommand("resume", "continue a run from its last good checkpoint");
  resume_cmd->add_option("dir", resume.dir, "run directory")->required();
  resume_cmd->add_option("--steps", resume.steps, "run to this absolute step (default: the run's target)")
      ->check(at_least(0));
  resume_cmd->add_option("--threads", resume.threads, "threads")->check(at_least(1));
  resume_cmd->add_flag("--quiet", resume.quiet, "no progress line");

  dragsim::BranchOptions branch;
  CLI::App* branch_cmd = app.add_subcommand("branch", "start a new run from a checkpoint with changed parameters");
  branch_cmd->add_option("checkpoint", branch.checkpoint, "checkpoint file (DIR/checkpoints/step_*.h5)")->required();
  branch_cmd->add_option("--out", branch.out_dir, "new run directory")->required();
  branch_cmd->add_option("--set", branch.overrides, "override a key: section.key=value (repeatable)");
  branch_cmd->add_option("--steps", branch.steps, "steps after the branch point (default run.steps)")
      ->check(at_least(0));
  branch_cmd->add_option("--threads", branch.threads, "threads")->check(at_least(1));
  branch_cmd->add_flag("--force", branch.force, "replace an existing output directory");
  branch_cmd->add_flag("--quiet", branch.quiet, "no progress line");

  std::string replay_dir, replay_out;
  long replay_step = 0;
  int tool_threads = 1;
  CLI::App* replay_cmd = app.add_subcommand("replay", "rebuild the exact state at any step of a run");
  replay_cmd->add_option("dir", replay_dir, "run directory")->required();
  replay_cmd->add_option("--step", replay_step, "the step to rebuild")->required()->check(at_least(0));
  replay_cmd->add_option("--out", replay_out, "output HDF5 file (checkpoint format)")->required();
  replay_cmd->add_option("--threads", tool_threads, "threads")->check(at_least(1));

  std::string audit_dir;
  CLI::App* audit_cmd = app.add_subcommand("audit", "re-run every checkpoint interval and compare digests");
  audit_cmd->add_option("dir", audit_dir, "run directory")->required();
  audit_cmd->add_option("--threads", tool_threads, "threads")->check(at_least(1));

  std::string inspect_path;
  CLI::App* inspect_cmd = app.add_subcommand("inspect", "show what a checkpoint or event stream holds");
  inspect_cmd->add_option("file", inspect_path, "checkpoint or event stream")->required();

  std::string export_source, export_out, export_format;
  long export_step = -1;
  dragsim::ExportWindow export_window;
  CLI::App* export_cmd = app.add_subcommand(
      "export", "write a state as a LAMMPS data file, CSV or VTK, or a window of a run as a GSD, H5MD or ParaView trajectory");
  export_cmd->add_option("source", export_source, "a checkpoint file, or a run directory with --step or --from/--to")
      ->required();
  export_cmd->add_option("--step", export_step, "replay the run directory to this step")->check(at_least(0));
  export_cmd->add_option("--from", export_window.from, "first step of a trajectory (one replay pass)")->check(at_least(0));
  export_cmd->add_option("--to", export_window.to, "last step of the trajectory")->check(at_least(0));
  export_cmd->add_option("--every", export_window.every, "steps between its frames (default 100)")->check(at_least(1));
  export_cmd->add_option("--out", export_out, "output file (.data, .csv or .vtk; .gsd, .h5md or .pvd)")->required();
  export_cmd->add_option("--format", export_format,
                         "lammps, csv or vtk; gsd, h5md or pvd (default: from the extension)");

  std::string chains_dir;
  long chains_step = 0;
  CLI::App* chains_cmd = app.add_subcommand("chains", "rebuild the contact network (force chains) at any step");
  chains_cmd->add_option("dir", chains_dir, "run directory")->required();
  chains_cmd->add_option("--step", chains_step, "the step")->required()->check(at_least(0));
  chains_cmd->add_option("--threads", tool_threads, "threads")->check(at_least(1));

  dragsim::EventsOptions events;
  bool events_no_positions = false;
  CLI::App* events_cmd =
      app.add_subcommand("events", "the contact-lifetime table of a run's event stream, by pair type and around the tracer");
  events_cmd->add_option("dir", events.dir, "run directory")->required();
  events_cmd->add_option("--from", events.from, "first step of the window (default: the stream's first)")->check(at_least(0));
  events_cmd->add_option("--to", events.to, "last step of the window (default: the stream's last)")->check(at_least(0));
  events_cmd->add_option("--out", events.out, "output FILE.h5 or FILE.csv (contacts.json beside it)")->required();
  events_cmd->add_flag("--no-positions", events_no_positions, "stream only, no replay: the position columns are NaN");
  events_cmd->add_option("--front-distance", events.front_gap,
                         "'in front of the tracer': contact point within this of its surface, in d (default 1.5)");
  events_cmd->add_option("--threads", tool_threads, "threads")->check(at_least(1));

  dragsim::MovieOptions movie;
  CLI::App* movie_cmd = app.add_subcommand("movie", "a video (MP4) of a replayed window: grains by speed, or force chains");
  movie_cmd->add_option("dir", movie.dir, "run directory")->required();
  movie_cmd->add_option("--from", movie.from, "the first frame's step")->required()->check(at_least(0));
  movie_cmd->add_option("--to", movie.to, "the last step of the window")->required()->check(at_least(0));
  movie_cmd->add_option("--every", movie.every, "steps between frames (default 100)")->check(at_least(1));
  movie_cmd->add_option("--out", movie.out, "output .mp4 (default DIR/movie/movie_FROM_TO.mp4)");
  movie_cmd->add_option("--color", movie.color, "speed (|v - V_tracer|, default) or force (force chains)");
  movie_cmd->add_option("--size", movie.size, "WIDTHxHEIGHT in pixels, both even (default 1920x960)");
  movie_cmd->add_option("--fps", movie.fps, "frames per second of the video (default 30)");
  movie_cmd->add_option("--threads", tool_threads, "threads")->check(at_least(1));

  std::vector<std::string> fields_dirs;
  dragsim::FieldOptions fields;
  CLI::App* fields_cmd = app.add_subcommand("fields", "fields in the tracer frame over a window, by replay");
  const WindowOptions fields_window = add_window(fields_cmd, fields_dirs, fields.from, fields.to, fields.every);
  for (CLI::Option* o : {fields_window.dirs, fields_window.from, fields_window.to}) o->required();
  fields_cmd->add_option("--bin", fields.bin, "bin side in d (default 2)");
  fields_cmd->add_option("--half-width", fields.half_width, "the grid spans +-this around the tracer (default 25)");
  fields_cmd->add_option("--threads", fields.threads, "threads")->check(at_least(1));

  std::vector<std::string> surface_dirs;
  dragsim::SurfaceOptions surface;
  std::string surface_profile;
  CLI::App* surface_cmd = app.add_subcommand("surface", "surface flow, separation angle and pressure round the tracer");
  // Not required: --profile needs neither (checked below).
  const WindowOptions surface_window = add_window(surface_cmd, surface_dirs, surface.from, surface.to, surface.every);
  surface_cmd->add_option("--profile", surface_profile,
                          "fit theta0 to a given profile instead (CSV with columns theta_deg,count,u_theta)");
  surface_cmd->add_option("--bins", surface.bins, "theta bins over [0, pi] (default 36)");
  surface_cmd->add_option("--out", surface.out, "output stem (default DIR/surface/surface_FROM_TO)");

  std::vector<std::string> analyze_dirs;
  dragsim::AnalyzeOptions analyze;
  CLI::App* analyze_cmd =
      app.add_subcommand("analyze", "one replay pass over a window for fields, surface flow and force chains");
  const WindowOptions analyze_window = add_window(analyze_cmd, analyze_dirs, analyze.from, analyze.to, analyze.every);
  for (CLI::Option* o : {analyze_window.dirs, analyze_window.from, analyze_window.to}) o->required();
  analyze_cmd->add_flag("--fields", analyze.fields, "fields in the tracer frame (as dragsim fields)");
  analyze_cmd->add_flag("--surface", analyze.surface, "surface flow and pressure (as dragsim surface)");
  analyze_cmd->add_option("--chains-every", analyze.chains_every, "force chains every M steps from --from (as dragsim chains)")
      ->check(at_least(1));
  analyze_cmd->add_option("--bin", analyze.bin, "fields: bin side in d (default 2)");
  analyze_cmd->add_option("--half-width", analyze.half_width, "fields: the grid spans +-this (default 25)");
  analyze_cmd->add_option("--bins", analyze.bins, "surface: theta bins over [0, pi] (default 36)");
  analyze_cmd->add_option("--surface-out", analyze.surface_out, "surface: output stem");
  analyze_cmd->add_option("--threads", analyze.threads, "threads")->check(at_least(1));

  std::vector<std::string> fit_dirs;
  std::string fit_out = "drag_fit";
  double fit_low = 0.1, fit_high = 0.3;
  CLI::App* fit_cmd = app.add_subcommand("fit", "fit F = F0 + alpha V^2 per density, and the power laws near jamming");
  fit_cmd->add_option("dirs", fit_dirs, "run directories (their summary.json)")->required();
  fit_cmd->add_option("--out", fit_out, "output stem (OUT.json, OUT.csv; default drag_fit)");
  fit_cmd->add_option("--v-low", fit_low, "lower end of the V window (default 0.1)");
  fit_cmd->add_option("--v-high", fit_high, "upper end of the V window (default 0.3)");

  dragsim::SweepOptions sweep;
  CLI::App* sweep_cmd = app.add_subcommand("sweep", "run phi x F_ex x seed (x friction) from a manifest, resumable");
  sweep_cmd->add_option("manifest", sweep.manifest, "sweep manifest TOML (see tools/src/sweep.hpp)")->required();
  sweep_cmd->add_option("--workers", sweep.workers, "runs at a time (default 2)")->check(at_least(1));
  sweep_cmd->add_option("--emit-slurm", sweep.emit_slurm, "write a script that submits the sweep as Slurm job arrays");
  sweep_cmd->add_option("--task", sweep.task, "run one job of the sweep (packing:K or point:K; for array tasks)");
  dragsim::SweepOptions collect;
  collect.collect = true;
  CLI::App* collect_cmd = app.add_subcommand("collect", "gather a finished sweep (local or Slurm) into its table");
  collect_cmd->add_option("manifest", collect.manifest, "sweep manifest TOML")->required();

  std::string resolve_path;
  std::vector<std::string> resolve_sets;
  dragsim::YieldOptions yield;
  CLI::App* yield_cmd =
      app.add_subcommand("yield", "measure the yield force F0 per density directly, by bisection over branched probes");
  yield_cmd->add_option("sources", yield.sources, "sweep manifests or folders of finished runs")->required();
  yield_cmd->add_option("--out", yield.out, "folder of the probes and yield.{json,csv} (default SOURCE/yield_probes)");
  yield_cmd->add_option("--tolerance", yield.tolerance, "stop when [stuck, flowing] is this narrow (default 0.01)");
  yield_cmd->add_option("--probe-tau", yield.probe_tau, "length of each probe, tau (default 100)");
  yield_cmd->add_option("--window-tau", yield.window_tau, "classify on the probe's last this-many tau (default 20)");
  yield_cmd->add_option("--stuck-speed", yield.stuck_speed,
                        "stuck: mean tracer speed over the window below this, d/tau (default 0.005)");
  yield_cmd->add_option("--decel", yield.decel,
                        "still decelerating: the window this fraction slower than the one before (default 0.05)");
  yield_cmd->add_option("--max-extensions", yield.max_extensions,
                        "run a decelerating probe on by --probe-tau at most this often (default 4)")
      ->check(at_least(0));
  yield_cmd->add_option("--workers", yield.workers, "probes at once (default 2)")->check(at_least(1));
  yield_cmd->add_option("--v-low", yield.v_low, "extrapolation: lower end of the V window (default 0.1)");
  yield_cmd->add_option("--v-high", yield.v_high, "extrapolation: upper end of the V window (default 0.3)");

  CLI::App* resolve_cmd = app.add_subcommand("resolve", "print a scenario with every key resolved");
  resolve_cmd->add_option("scenario", resolve_path, "scenario TOML file; omit for the defaults");
  resolve_cmd->add_option("--set", resolve_sets, "override a key: section.key=value (repeatable)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  try {
    choose_wait_policy(std::max({run.threads, resume.threads, branch.threads, tool_threads, analyze.threads, fields.threads}));
    // A scenario may be named by what the installation holds: `dragsim run demo`.
    run.scenario_path = dragsim::find_scenario(run.scenario_path);
    resolve_path = dragsim::find_scenario(resolve_path);
    if (*run_cmd) return dragsim::run_command(run);
    if (*resume_cmd) return dragsim::resume_command(resume);
    if (*branch_cmd) return dragsim::branch_command(branch);
    if (*replay_cmd) return dragsim::replay_command(replay_dir, replay_step, replay_out, tool_threads);
    if (*audit_cmd) return dragsim::audit_command(audit_dir, tool_threads);
    if (*inspect_cmd) return dragsim::inspect_command(inspect_path);
    if (*export_cmd)
      return dragsim::export_command(export_source, export_step, export_out, export_format, export_window);
    if (*chains_cmd) return dragsim::chains_command(chains_dir, chains_step, tool_threads);
    if (*events_cmd) {
      events.positions = !events_no_positions;
      events.threads = tool_threads;
      return dragsim::events_command(events);
    }
    if (*fields_cmd) return dragsim::fields_command(fields_dirs, fields);
    if (*movie_cmd) {
      movie.threads = tool_threads;
      return dragsim::movie_command(movie);
    }
    if (*surface_cmd) {
      if (!surface_profile.empty()) {
        if (!surface_dirs.empty() || surface_window.from->count() || surface_window.to->count())
          throw dragsim::InputError("surface --profile FILE fits a given profile: give no run directory or window");
        return dragsim::surface_profile_command(surface_profile, surface.out);
      }
      if (surface_dirs.empty() || !surface_window.from->count() || !surface_window.to->count())
        throw dragsim::InputError("surface: give run directories with --from and --to (or --profile FILE.csv)");
      return dragsim::surface_command(surface_dirs, surface);
    }
    if (*analyze_cmd) return dragsim::analyze_command(analyze_dirs, analyze);
    if (*fit_cmd) return dragsim::fit_command(fit_dirs, fit_out, fit_low, fit_high);
    if (*yield_cmd) return dragsim::yield_command(yield);
    if (*sweep_cmd) return dragsim::sweep_command(sweep);
    if (*collect_cmd) return dragsim::sweep_command(collect);
    if (*resolve_cmd) {
      dragsim::Scenario s = resolve_path.empty() ? dragsim::Scenario() : dragsim::Scenario::from_file(resolve_path);
      s.apply_overrides(resolve_sets);
      (void)s.model();  // cross-key checks
      std::fputs(s.to_toml().c_str(), stdout);
      return 0;
    }
  } catch (const dragsim::ScenarioError& e) {
    std::fprintf(stderr, "dragsim: scenario error: %s\n", e.what());
    return 2;
  } catch (const dragsim::InputError& e) {
    std::fprintf(stderr, "dragsim: input error: %s\n", e.what());
    return 2;
  } catch (const dragsim::PackingError& e) {
    std::fprintf(stderr, "dragsim: packing error: %s\n", e.what());
    return 2;
  } catch (const dragsim::CheckpointError& e) {
    std::fprintf(stderr, "dragsim: checkpoint error: %s\n", e.what());
    return 2;
  } catch (const dragsim::EventStreamError& e) {
    std::fprintf(stderr, "dragsim: event stream error: %s\n", e.what());
    return 2;
  } catch (const dragsim::RunFailure& e) {
    std::fprintf(stderr, "dragsim: run failed: %s\n", e.what());
    return 1;
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "dragsim: invalid scene: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dragsim: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
