#include "replay/analyze.hpp"

#include <chrono>
#include <cstdio>
#include <memory>

#include "checkpoint/errors.hpp"
#include "replay/chains.hpp"

namespace dragsim {

int analyze_command(const std::vector<std::string>& dirs, const AnalyzeOptions& o) {
  if (!o.fields && !o.surface && o.chains_every <= 0)
    throw InputError("analyze: ask for at least one of --fields, --surface, --chains-every M");
  if (o.chains_every < 0) throw InputError("analyze: --chains-every must be >= 1");
  if (o.chains_every > 0 && o.from < 1) throw InputError("analyze: force chains need --from >= 1 (a replayed step)");
  std::unique_ptr<FieldObserver> fields;
  std::unique_ptr<SurfaceObserver> surface;
  std::unique_ptr<ChainObserver> chains;
  std::vector<Observer*> observers;
  if (o.fields) {
    fields = std::make_unique<FieldObserver>(FieldOptions{o.from, o.to, o.every, o.bin, o.half_width, o.threads});
    observers.push_back(fields.get());
  }
  if (o.surface) {
    surface = std::make_unique<SurfaceObserver>(SurfaceOptions{o.from, o.to, o.every, o.bins, o.surface_out}, dirs.size());
    observers.push_back(surface.get());
  }
  if (o.chains_every > 0) {
    chains = std::make_unique<ChainObserver>(SampleSteps{o.from, o.to, o.chains_every});
    observers.push_back(chains.get());
  }
  const auto start = std::chrono::steady_clock::now();
  const long stepped = replay_pass(dirs, o.from, o.to, o.threads, observers);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (fields) fields->write(dirs.front());
  if (surface) surface->write(dirs.front());
  std::printf("analyze: one pass over steps %ld..%ld of %zu run(s): %ld steps replayed in %.2f s\n", o.from, o.to,
              dirs.size(), stepped, seconds);
  return 0;
}

}  // namespace dragsim
