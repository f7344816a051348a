// The `dragsim` Python module's C++ half (`dragsim._core`): thin bindings over the C++ readers
// and the replay, never a second implementation. The Python half (python/dragsim/__init__.py)
// shapes what these return into numpy structured arrays and small objects.
//
// Every call that reads files, replays or runs releases the GIL while C++ works, and builds
// its Python objects only after taking it back. The C++ work of all calls is serialised by one
// lock, taken after the GIL is released (never the other way round, so no deadlock): Debian's
// libhdf5 is the serial build, not thread-safe. Other Python threads run meanwhile. C++ errors
// become the module's exceptions with the C++ message (see the translator at the end).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstring>
#include <filesystem>
#include <mutex>
#include <string>
#include <vector>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/digest_text.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/run_directory.hpp"
#include "checkpoint/scenario.hpp"
#include "checkpoint/source_version.hpp"
#include "engine/packing.hpp"
#include "engine/simulation.hpp"
#include "replay/chains.hpp"
#include "replay/event_stream.hpp"
#include "replay/fields.hpp"
#include "replay/installation.hpp"
#include "replay/observer.hpp"
#include "replay/replay.hpp"
#include "tools/src/run_command.hpp"
#include "tools/src/tracer_log.hpp"

namespace py = pybind11;
namespace fs = std::filesystem;
using namespace dragsim;

namespace {

// Held by the C++ work of every call (with the GIL released): see the top of the file.
std::mutex cpp_work;

// Releases the GIL, then takes the work lock, for the lifetime of the object.
struct CppWork {
  py::gil_scoped_release release;
  std::lock_guard<std::mutex> lock{cpp_work};
};

template <typename T, class Allocator>
py::array_t<T> to_numpy(const std::vector<T, Allocator>& v) {
  py::array_t<T> a(static_cast<py::ssize_t>(v.size()));
  if (!v.empty()) std::memcpy(a.mutable_data(), v.data(), v.size() * sizeof(T));
  return a;
}

// A TOML table (toml++, the project's reader) as nested Python dicts.
py::object toml_to_python(const toml::node& node) {
  if (const toml::table* t = node.as_table()) {
    py::dict d;
    for (const auto& [key, value] : *t) d[py::str(std::string(key.str()))] = toml_to_python(value);
    return d;
  }
  if (const toml::array* a = node.as_array()) {
    py::list l;
    for (const toml::node& value : *a) l.append(toml_to_python(value));
    return l;
  }
  if (auto v = node.value_exact<bool>()) return py::bool_(*v);
  if (auto v = node.value_exact<std::int64_t>()) return py::int_(*v);
  if (auto v = node.value_exact<double>()) return py::float_(*v);
  if (auto v = node.value_exact<std::string>()) return py::str(*v);
  return py::none();
}

// The run's resolved scenario (DIR/scenario.toml), checked by the C++ reader, as a dict.
py::object scenario_of(const std::string& dir) {
  std::string toml_text;
  {
    CppWork work;
    const RunDirectory run(dir);
    if (!fs::exists(run.scenario())) throw InputError(run.scenario().string() + " does not exist (not a run directory?)");
    toml_text = Scenario::from_file(run.scenario().string()).to_toml();
  }
  return toml_to_python(toml::parse(toml_text));
}

py::list checkpoint_steps(const std::string& dir) {
  const RunDirectory run(dir);
  if (!fs::is_directory(run.root())) throw InputError("run directory " + dir + " does not exist");
  py::list steps;
  for (const auto& [step, path] : run.list_checkpoints()) steps.append(step);
  return steps;
}

long target_step(const std::string& dir) {
  const RunDirectory run(dir);
  if (!fs::exists(run.record())) throw InputError(run.record().string() + " does not exist (not a run directory?)");
  return run.read_record().target_step;
}

// tracer.csv by column (the C++ reader: torn last lines are dropped as dragsim drops them).
py::dict tracer_columns(const std::string& dir) {
  std::vector<TracerRow> rows;
  {
    CppWork work;
    const RunDirectory run(dir);
    if (!fs::exists(run.tracer_csv())) throw InputError(run.tracer_csv().string() + " does not exist");
    rows = read_tracer_log(run.tracer_csv());
  }
  const std::size_t n = rows.size();
  py::array_t<long> step(static_cast<py::ssize_t>(n));
  std::vector<std::pair<const char*, double TracerRow::*>> columns = {
      {"time", &TracerRow::time},         {"x", &TracerRow::x},
      {"y", &TracerRow::y},               {"vx", &TracerRow::vx},
      {"vy", &TracerRow::vy},             {"fx_contact", &TracerRow::fx_contact},
      {"fy_contact", &TracerRow::fy_contact}, {"omega", &TracerRow::omega},
      {"grains_vx", &TracerRow::grains_vx}, {"wall_fx", &TracerRow::wall_fx},
      {"plate_fx", &TracerRow::plate_fx}};
  py::dict d;
  for (std::size_t i = 0; i < n; ++i) step.mutable_at(i) = rows[i].step;
  d["step"] = step;
  for (const auto& [name, member] : columns) {
    py::array_t<double> a(static_cast<py::ssize_t>(n));
    for (std::size_t i = 0; i < n; ++i) a.mutable_at(i) = rows[i].*member;
    d[name] = a;
  }
  return d;
}

// The complete state of a simulation as arrays, and `chain` (its touching pairs with their
// forces, when the engine has evaluated them: not at a freshly restored step) as columns.
py::dict state_dict(const Simulation& sim, const std::string& from_path, const std::vector<ChainContact>* chain) {
  const Bodies& b = sim.bodies();
  py::dict d;
  d["step"] = sim.step_count();
  d["time"] = sim.time();
  d["digest"] = hex_digest(sim.state_digest());
  d["replayed_from"] = from_path;
  d["has_tracer"] = sim.has_tracer();
  d["box"] = py::make_tuple(sim.model().box_x, sim.model().box_y);
  d["x"] = to_numpy(b.x);
  d["y"] = to_numpy(b.y);
  d["image_x"] = to_numpy(b.image_x);
  d["image_y"] = to_numpy(b.image_y);
  d["vx"] = to_numpy(b.vx);
  d["vy"] = to_numpy(b.vy);
  d["omega"] = to_numpy(b.omega);
  d["fx"] = to_numpy(b.fx);
  d["fy"] = to_numpy(b.fy);
  d["torque"] = to_numpy(b.torque);
  d["radius"] = to_numpy(b.radius);
  d["mass"] = to_numpy(b.mass);
  if (chain) {
    const ChainColumns c = chain_columns(*chain);
    d["pair_first"] = to_numpy(c.first);
    d["pair_second"] = to_numpy(c.second);
    d["pair_normal_force"] = to_numpy(c.normal_force);
    d["pair_tangential_force"] = to_numpy(c.tangential_force);
  }
  return d;
}

// The exact state at `step` by replay. With the forces, the replay starts strictly before
// the step (the last force evaluation must exist); the bits of the state are the same either way.
py::dict state_at(const std::string& dir, long step, int threads) {
  std::optional<ReplayedState> r;
  std::vector<ChainContact> chain;
  bool with_forces = true;
  {
    CppWork work;
    const RunDirectory run(dir);
    bool earlier = false;
    for (const auto& [s, path] : run.list_checkpoints()) earlier = earlier || s < step;
    with_forces = earlier;  // step 0 (or the first checkpoint's step): no evaluation yet
    r.emplace(replay_to(dir, step, threads, with_forces));
    if (with_forces) r->sim.force_chain(chain);
  }
  return state_dict(r->sim, r->from_path, with_forces ? &chain : nullptr);
}

// The valid prefix of the event stream, filtered by kind and step, as flat columns.
py::dict events_of(const std::string& path, const std::string& kind, long start, long stop) {
  const bool all = kind.empty();
  auto want = [&](const char* k) { return all || kind == k; };
  std::vector<std::int64_t> b_step, e_step, s_step, d_step, c_step;
  std::vector<std::uint32_t> b_first, b_second, e_first, e_second;
  std::vector<double> s_cols[8];
  std::vector<std::uint64_t> d_value;
  std::vector<std::int64_t> c_offsets{0};
  std::vector<std::uint32_t> c_first, c_second;
  std::vector<double> c_fn, c_ft;
  StreamContents s;
  {
    CppWork work;
    s = scan_event_stream(path, [&](Event&& e) {
      std::visit(
          [&](auto& ev) {
            using T = std::decay_t<decltype(ev)>;
            if (ev.step < start || ev.step > stop) return;
            if constexpr (std::is_same_v<T, ContactBegin>) {
              if (!want("contact_begin")) return;
              b_step.push_back(ev.step), b_first.push_back(ev.first), b_second.push_back(ev.second);
            } else if constexpr (std::is_same_v<T, ContactEnd>) {
              if (!want("contact_end")) return;
              e_step.push_back(ev.step), e_first.push_back(ev.first), e_second.push_back(ev.second);
            } else if constexpr (std::is_same_v<T, TracerSampleEvent>) {
              if (!want("tracer")) return;
              s_step.push_back(ev.step);
              const double v[8] = {ev.time, ev.x, ev.y, ev.vx, ev.vy, ev.fx_contact, ev.fy_contact, ev.omega};
              for (int i = 0; i < 8; ++i) s_cols[i].push_back(v[i]);
            } else if constexpr (std::is_same_v<T, DigestEvent>) {
              if (!want("digest")) return;
              d_step.push_back(ev.step), d_value.push_back(ev.digest);
            } else {
              if (!want("chains")) return;
              c_step.push_back(ev.step);
              c_first.insert(c_first.end(), ev.first.begin(), ev.first.end());
              c_second.insert(c_second.end(), ev.second.begin(), ev.second.end());
              c_fn.insert(c_fn.end(), ev.normal_force.begin(), ev.normal_force.end());
              c_ft.insert(c_ft.end(), ev.tangential_force.begin(), ev.tangential_force.end());
              c_offsets.push_back(static_cast<std::int64_t>(c_first.size()));
            }
          },
          e);
    });
  }
  py::dict d;
  d["fingerprint"] = s.fingerprint;
  d["provenance"] = s.provenance;
  d["tail"] = stream_tail_name(s.tail);
  d["problem"] = s.problem;
  d["valid_bytes"] = s.valid_bytes;
  d["file_bytes"] = s.file_bytes;
  d["frames"] = s.frame_ends.size();
  d["begin_step"] = to_numpy(b_step), d["begin_first"] = to_numpy(b_first), d["begin_second"] = to_numpy(b_second);
  d["end_step"] = to_numpy(e_step), d["end_first"] = to_numpy(e_first), d["end_second"] = to_numpy(e_second);
  d["tracer_step"] = to_numpy(s_step);
  const char* names[8] = {"time", "x", "y", "vx", "vy", "fx_contact", "fy_contact", "omega"};
  for (int i = 0; i < 8; ++i) d[py::str(std::string("tracer_") + names[i])] = to_numpy(s_cols[i]);
  d["digest_step"] = to_numpy(d_step);
  d["digest_value"] = to_numpy(d_value);
  d["chain_step"] = to_numpy(c_step);
  d["chain_offsets"] = to_numpy(c_offsets);
  d["chain_first"] = to_numpy(c_first), d["chain_second"] = to_numpy(c_second);
  d["chain_normal_force"] = to_numpy(c_fn), d["chain_tangential_force"] = to_numpy(c_ft);
  return d;
}

// The force-chain network at `step` and its statistics (replay/chains.hpp), with the state.
py::dict chains_at(const std::string& dir, long step, int threads) {
  if (step < 1) throw InputError("chains: step must be >= 1 (the forces need a replayed step; step 0 has none)");
  std::optional<ReplayedState> r;
  std::vector<ChainContact> chain;
  ChainStatistics stats;
  {
    CppWork work;
    r.emplace(replay_to(dir, step, threads, true));
    r->sim.force_chain(chain);
    stats = chain_statistics(chain, r->sim.bodies().size(), r->sim.has_tracer());
  }
  py::dict d = state_dict(r->sim, r->from_path, &chain);
  py::dict st;
  st["contacts"] = stats.contacts;
  st["coordination"] = stats.coordination;
  st["coordination_without_rattlers"] = stats.coordination_without_rattlers;
  st["rattler_fraction"] = stats.rattler_fraction;
  st["mean_normal_force"] = stats.mean_normal_force;
  st["force_histogram"] = to_numpy(stats.force_histogram);
  d["statistics"] = st;
  return d;
}

// Fields in the tracer frame over [from, to] every `every` steps, over one run or an
// ensemble: the FieldObserver of `dragsim fields`, in one replay pass, no files written.
py::dict fields_over(const std::vector<std::string>& dirs, long from, long to, long every, double bin,
                     double half_width, int threads) {
  FieldMaps m;
  {
    CppWork work;
    FieldOptions o;
    o.from = from, o.to = to, o.every = every, o.bin = bin, o.half_width = half_width, o.threads = threads;
    FieldObserver observer(o);
    replay_pass(dirs, from, to, threads, {&observer});
    m = observer.maps();
    if (m.samples == 0) throw InputError("fields: no sample in the window");
  }
  py::dict d;
  d["side"] = m.side;
  d["samples"] = m.samples;
  d["bin"] = bin;
  d["half_width"] = half_width;
  for (const auto& [name, values] : m.named()) {
    py::array_t<double> a({static_cast<py::ssize_t>(m.side), static_cast<py::ssize_t>(m.side)});
    if (!values->empty()) std::memcpy(a.mutable_data(), values->data(), values->size() * sizeof(double));
    d[name] = a;
  }
  return d;
}

// `dragsim run SCENARIO --out OUT [--steps N] [--threads T] [--set k=v ...] [--initial F]`.
int start_run(const std::string& scenario, const std::string& out, long steps, int threads,
              const std::vector<std::string>& overrides, const std::string& initial, bool force, bool quiet) {
  CppWork work;
  RunOptions o;
  o.scenario_path = find_scenario(scenario);
  o.out_dir = out;
  o.steps = steps;
  o.threads = threads;
  o.overrides = overrides;
  o.initial_file = initial;
  o.force = force;
  o.quiet = quiet;
  return run_command(o);
}

}  // namespace

PYBIND11_MODULE(_core, m) {
  m.doc() = "dragsim's C++ readers and replay (use the `dragsim` package, not this module)";
  // The exception classes live in the Python half (dragsim/__init__.py) so that they can
  // derive from the right builtins; they are handed in once at import.
  // Never destroyed: it must outlive the interpreter's teardown.
  static py::dict* error_classes = new py::dict();
  m.def("_set_error_classes", [](py::dict classes) { *error_classes = classes; });
  py::register_exception_translator([](std::exception_ptr p) {
    auto raise = [](const char* name, const std::exception& e) {
      if (error_classes->contains(name))
        PyErr_SetString((*error_classes)[name].ptr(), e.what());
      else
        PyErr_SetString(PyExc_RuntimeError, e.what());
    };
    try {
      if (p) std::rethrow_exception(p);
    } catch (const ScenarioError& e) {
      raise("ScenarioError", e);
    } catch (const InputError& e) {
      raise("InputError", e);
    } catch (const PackingError& e) {
      raise("InputError", e);
    } catch (const CheckpointError& e) {
      raise("CheckpointError", e);
    } catch (const EventStreamError& e) {
      raise("EventStreamError", e);
    } catch (const RunFailure& e) {
      raise("RunFailure", e);
    } catch (const std::invalid_argument& e) {
      raise("InputError", e);
    } catch (const std::exception& e) {
      raise("Error", e);  // anything else C++ throws (a filesystem error, say) is still a dragsim.Error
    }
  });
  m.def("version", [] { return std::string(DRAGSIM_VERSION); });
  m.def("source_version", [] { return source_version(); });
  m.def("build_fingerprint", [] { return build_fingerprint(); });
  m.def("scenario", &scenario_of, py::arg("dir"));
  m.def("checkpoint_steps", &checkpoint_steps, py::arg("dir"));
  m.def("target_step", &target_step, py::arg("dir"));
  m.def("tracer", &tracer_columns, py::arg("dir"));
  m.def("state", &state_at, py::arg("dir"), py::arg("step"), py::arg("threads") = 1);
  m.def("events", &events_of, py::arg("path"), py::arg("kind"), py::arg("start"), py::arg("stop"));
  m.def("chains", &chains_at, py::arg("dir"), py::arg("step"), py::arg("threads") = 1);
  m.def("fields", &fields_over, py::arg("dirs"), py::arg("start"), py::arg("stop"), py::arg("every"),
        py::arg("bin"), py::arg("half_width"), py::arg("threads"));
  m.def("run", &start_run, py::arg("scenario"), py::arg("out"), py::arg("steps"), py::arg("threads"),
        py::arg("overrides"), py::arg("initial"), py::arg("force"), py::arg("quiet"));
}
