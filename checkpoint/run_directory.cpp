#include "checkpoint/run_directory.hpp"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/errors.hpp"

namespace dragsim {
namespace fs = std::filesystem;

fs::path RunDirectory::checkpoint(long step) const {
  char name[64];
  std::snprintf(name, sizeof name, "step_%012ld.h5", step);
  return checkpoints() / name;
}

std::vector<std::pair<long, fs::path>> RunDirectory::list_checkpoints() const {
  std::vector<std::pair<long, fs::path>> found;
  std::error_code ec;
  if (!fs::is_directory(checkpoints(), ec)) return found;
  for (const auto& entry : fs::directory_iterator(checkpoints(), ec)) {
    const std::string name = entry.path().filename().string();
    long step = -1;
    char tail[8] = {0};
    if (name.size() == 20 && std::sscanf(name.c_str(), "step_%12ld.%2s", &step, tail) == 2 &&
        std::string(tail) == "h5")
      found.emplace_back(step, entry.path());
  }
  std::sort(found.begin(), found.end());
  return found;
}

void RunDirectory::write_record(const RunRecord& r) const {
  nlohmann::ordered_json j;
  j["target_step"] = r.target_step;
  j["initial_file"] = r.initial_file;
  j["branched_from"] = r.branched_from;
  j["branched_at_step"] = r.branched_at_step;
  j["branched_digest"] = r.branched_digest;
  j["initial_state"] = r.initial_state;
  j["source_version"] = r.source_version;
  write_file_atomically(record(), j.dump(2) + "\n");
}

RunRecord RunDirectory::read_record() const {
  std::ifstream in(record());
  if (!in) throw InputError(root_.string() + " is not a dragsim run directory (no run.json)");
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    RunRecord r;
    r.target_step = j.at("target_step").get<long>();
    r.initial_file = j.at("initial_file").get<std::string>();
    r.branched_from = j.at("branched_from").get<std::string>();
    r.branched_at_step = j.at("branched_at_step").get<long>();
    r.branched_digest = j.at("branched_digest").get<std::string>();
    r.initial_state = j.value("initial_state", nlohmann::json::object());
    r.source_version = j.value("source_version", std::string());  // runs before 2026-12-15 lack it
    return r;
  } catch (const std::exception& e) {
    throw InputError(record().string() + " is damaged: " + e.what());
  }
}

}  // namespace dragsim
