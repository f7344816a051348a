// The `dragsim` command line. Exit codes: 0 success, 2 bad input or usage, 1 a failure
// while running.
#include <CLI/CLI.hpp>
#include <cstdio>

#include "engine/packing.hpp"
#include "tools/src/initial_state.hpp"
#include "tools/src/run_command.hpp"
#include "tools/src/scenario.hpp"

int main(int argc, char** argv) {
  CLI::App app{"dragsim: a deterministic 2D DEM simulator of a disk dragged through granular matter"};
  app.require_subcommand(1);

  dragsim::RunOptions run;
  CLI::App* run_cmd = app.add_subcommand("run", "run a scenario into a new output directory");
  run_cmd->add_option("scenario", run.scenario_path, "scenario TOML file (see scenarios/base.toml)")->required();
  run_cmd->add_option("--out", run.out_dir, "output directory (must not exist unless --force)")->required();
  run_cmd->add_option("--steps", run.steps, "number of steps (overrides run.steps)")->check(CLI::NonNegativeNumber);
  run_cmd->add_option("--threads", run.threads, "threads; results are identical for any count")->check(CLI::PositiveNumber);
  run_cmd->add_option("--set", run.overrides, "override a key: section.key=value (repeatable)");
  run_cmd->add_option("--initial", run.initial_file,
                      "start from grains in FILE (LAMMPS data file, atom_style sphere, or CSV with x,y,diameter) "
                      "instead of a packing; grains overlapping the tracer are removed and counted");
  run_cmd->add_flag("--force", run.force, "allow writing into an existing output directory");
  run_cmd->add_flag("--quiet", run.quiet, "no progress line");

  std::string resolve_path;
  std::vector<std::string> resolve_sets;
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
    if (*run_cmd) return dragsim::run_command(run);
    if (*resolve_cmd) {
      dragsim::Scenario s = resolve_path.empty() ? dragsim::Scenario() : dragsim::Scenario::from_file(resolve_path);
      for (const std::string& o : resolve_sets) s.apply_override(o);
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
