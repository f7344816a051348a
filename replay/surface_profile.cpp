#include "replay/surface_profile.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <vector>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/errors.hpp"
#include "replay/separation.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

std::vector<std::string> split_row(std::string line) {
  if (!line.empty() && line.back() == '\r') line.pop_back();  // files written on Windows
  std::vector<std::string> cells;
  std::stringstream s(line);
  std::string cell;
  while (std::getline(s, cell, ',')) {
    const auto first = cell.find_first_not_of(" \t"), last = cell.find_last_not_of(" \t");
    cells.push_back(first == std::string::npos ? "" : cell.substr(first, last - first + 1));
  }
  if (!line.empty() && line.back() == ',') cells.emplace_back();
  return cells;
}

// The whole cell must be a number; "nan" is one (an empty bin's velocity).
double number(const std::string& cell, const std::string& where, const std::string& column) {
  double v = 0.0;
  const char* begin = cell.data() + (cell.size() > 1 && cell[0] == '+' && cell[1] != '-');  // from_chars refuses a '+'
  const char* end = cell.data() + cell.size();
  const auto [ptr, ec] = std::from_chars(begin, end, v);
  if (cell.empty() || ec != std::errc() || ptr != end)
    throw InputError(where + ": " + column + " is not a number: '" + cell + "'");
  return v;
}

}  // namespace

int surface_profile_command(const std::string& csv_path, const std::string& out_stem) {
  std::ifstream in(csv_path);
  if (!in) throw InputError(csv_path + ": cannot open the file (missing or unreadable)");
  std::string line;
  if (!std::getline(in, line)) throw InputError(csv_path + ":1: empty file, no header");
  const std::vector<std::string> header = split_row(line);
  const char* names[3] = {"theta_deg", "count", "u_theta"};
  std::size_t col[3];
  for (int c = 0; c < 3; ++c) {
    const auto it = std::find(header.begin(), header.end(), names[c]);
    if (it == header.end()) throw InputError(csv_path + ":1: the header has no column " + names[c]);
    col[c] = static_cast<std::size_t>(it - header.begin());
  }

  std::vector<double> theta, count, u;
  for (int number_of_line = 2; std::getline(in, line); ++number_of_line) {
    const std::string where = csv_path + ":" + std::to_string(number_of_line);
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;  // blank line
    const std::vector<std::string> cells = split_row(line);
    if (cells.size() != header.size())
      throw InputError(where + ": " + std::to_string(cells.size()) + " cells, the header has " +
                       std::to_string(header.size()));
    const double th = number(cells[col[0]], where, "theta_deg");
    const double n = number(cells[col[1]], where, "count");
    const double ut = number(cells[col[2]], where, "u_theta");
    if (!(th >= 0.0 && th <= 180.0)) throw InputError(where + ": theta_deg " + cells[col[0]] + " is outside [0, 180]");
    if (!theta.empty() && !(th * M_PI / 180.0 > theta.back()))
      throw InputError(where + ": theta_deg " + cells[col[0]] + " does not increase");
    if (!(n >= 0.0) || std::isinf(n)) throw InputError(where + ": count " + cells[col[1]] + " is negative or not finite");
    theta.push_back(th * M_PI / 180.0);
    count.push_back(n);
    u.push_back(ut);
  }
  int usable = 0;
  for (std::size_t i = 0; i < u.size(); ++i) usable += count[i] > 0.0 && std::isfinite(u[i]);
  if (usable < 4)
    throw InputError(csv_path + ": only " + std::to_string(usable) +
                     " bins with grains and a finite u_theta; the fit needs at least 4");

  const SeparationFit fit = fit_separation_angle_bootstrap(theta, u, count);
  const double deg = 180.0 / M_PI;
  const bool undetermined = fit.theta0_lowest < fit.theta0;

  fs::path stem = out_stem;
  if (stem.empty()) stem = fs::path(csv_path).replace_extension("").string() + "_separation";
  if (stem.has_parent_path()) fs::create_directories(stem.parent_path());
  nlohmann::ordered_json j;
  j["source"] = csv_path;
  j["theta0_deg"] = fit.theta0 * deg;
  j["theta0_stderr_deg"] = std::isfinite(fit.theta0_stderr) ? nlohmann::ordered_json(fit.theta0_stderr * deg) : nullptr;
  j["theta0_lowest_deg"] = fit.theta0_lowest * deg;
  j["amplitude"] = fit.amplitude;
  j["bins_used"] = fit.bins_used;
  j["method"] = "u_theta = -A sin(theta) for theta >= theta0, 0 for theta < theta0 (Takada & Hayakawa), each bin "
                "compared with the model's average over it; weighted least squares with the bin counts as weights, "
                "theta0 continuous; bins without grains ignored; where several theta0 fit equally (empty bins below "
                "theta0) the largest is taken and theta0_lowest_deg is the smallest; error: standard deviation of "
                "theta0 over 200 residual-bootstrap replicas (count-scaled residuals resampled onto the fit)";
  write_file_atomically(stem.string() + ".json", j.dump(2) + "\n");
  std::printf("theta0 = %.1f deg (+- %.1f), A = %.3f, %d bins used", fit.theta0 * deg, fit.theta0_stderr * deg,
              fit.amplitude, fit.bins_used);
  if (undetermined) std::printf(" (empty bins below: any theta0 from %.1f deg fits equally)", fit.theta0_lowest * deg);
  std::printf("\n");
  return 0;
}

}  // namespace dragsim
