// Readers for --initial. Grain ids are assigned in file order; the engine re-sorts nothing.
#include "tools/src/initial_state.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "checkpoint/errors.hpp"
#include "engine/contact_list.hpp"

namespace dragsim {
namespace {

std::vector<std::string> split(const std::string& line, char sep) {
  std::vector<std::string> out;
  if (sep == ' ') {
    std::istringstream in(line);
    for (std::string w; in >> w;) out.push_back(w);
    return out;
  }
  std::string cell;
  std::istringstream in(line);
  while (std::getline(in, cell, sep)) {
    const auto b = cell.find_first_not_of(" \t\r"), e = cell.find_last_not_of(" \t\r");
    out.push_back(b == std::string::npos ? "" : cell.substr(b, e - b + 1));
  }
  return out;
}

double number(const std::string& s, const std::string& where) {
  try {
    std::size_t used = 0;
    const double v = std::stod(s, &used);
    if (used != s.size() || !std::isfinite(v)) throw std::invalid_argument(s);
    return v;
  } catch (const std::exception&) {
    throw InputError(where + ": '" + s + "' is not a number");
  }
}

GrainSet read_lammps(std::istream& in, const std::string& path) {
  GrainSet g;
  std::string line;
  long atoms = -1, line_no = 0;
  double xlo = 0, xhi = 0, ylo = 0, yhi = 0;
  bool in_atoms = false;
  std::vector<std::pair<long, std::vector<double>>> rows;  // id -> diameter, x, y
  while (std::getline(in, line)) {
    ++line_no;
    if (line_no == 1) continue;  // LAMMPS always skips the first line: a free-form title
    const std::string where = path + ":" + std::to_string(line_no);
    const std::string content = line.substr(0, line.find('#'));
    const auto w = split(content, ' ');
    if (w.empty()) continue;
    if (!in_atoms) {
      if (w.size() >= 2 && w[1] == "atoms") atoms = static_cast<long>(number(w[0], where));
      else if (w.size() >= 4 && w[2] == "xlo") { xlo = number(w[0], where); xhi = number(w[1], where); }
      else if (w.size() >= 4 && w[2] == "ylo") { ylo = number(w[0], where); yhi = number(w[1], where); }
      else if (w[0] == "Atoms") {
        // The style hint is a comment ("Atoms # sphere"), stripped from `content`: read it from `line`.
        const auto hash = line.find('#');
        const auto style = hash == std::string::npos ? std::vector<std::string>{} : split(line.substr(hash + 1), ' ');
        if (!style.empty() && style[0] != "sphere")
          throw InputError(where + ": Atoms section is '" + style[0] + "', expected atom_style sphere");
        in_atoms = true;
      }
      continue;
    }
    if (std::isalpha(static_cast<unsigned char>(w[0][0]))) {  // next section (Velocities, ...)
      if (static_cast<long>(rows.size()) >= atoms) break;
      throw InputError(where + ": section '" + w[0] + "' starts after " + std::to_string(rows.size()) +
                       " of " + std::to_string(atoms) + " atoms");
    }
    // atom_style sphere: id type diameter density x y z [ix iy iz]
    if (w.size() < 7) throw InputError(where + ": expected 'id type diameter density x y z' (atom_style sphere)");
    rows.push_back({static_cast<long>(number(w[0], where)),
                    {number(w[2], where), number(w[4], where), number(w[5], where)}});
  }
  if (atoms < 0) throw InputError(path + ": no 'N atoms' header line: not a LAMMPS data file?");
  if (static_cast<long>(rows.size()) != atoms)
    throw InputError(path + ": header says " + std::to_string(atoms) + " atoms, Atoms section has " +
                     std::to_string(rows.size()) + " (truncated file?)");
  std::sort(rows.begin(), rows.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  g.has_box = true;
  g.box_x = xhi - xlo;
  g.box_y = yhi - ylo;
  for (const auto& [id, r] : rows) {
    if (!(r[0] > 0)) throw InputError(path + ": atom " + std::to_string(id) + " has diameter " + std::to_string(r[0]));
    g.diameter.push_back(r[0]);
    g.x.push_back(r[1] - xlo);
    g.y.push_back(r[2] - ylo);
  }
  return g;
}

GrainSet read_csv(std::istream& in, const std::string& path) {
  GrainSet g;
  std::string line;
  long line_no = 0;
  int cx = -1, cy = -1, cd = -1;
  while (std::getline(in, line)) {
    ++line_no;
    const std::string where = path + ":" + std::to_string(line_no);
    if (line.find_first_not_of(" \t\r") == std::string::npos || line[0] == '#') continue;
    const auto cells = split(line, ',');
    if (cx < 0) {
      for (int c = 0; c < static_cast<int>(cells.size()); ++c) {
        if (cells[c] == "x") cx = c;
        if (cells[c] == "y") cy = c;
        if (cells[c] == "diameter" || cells[c] == "d") cd = c;
      }
      if (cx < 0 || cy < 0 || cd < 0)
        throw InputError(where + ": CSV header must name columns x, y and diameter");
      continue;
    }
    const int need = std::max({cx, cy, cd});
    if (static_cast<int>(cells.size()) <= need)
      throw InputError(where + ": expected " + std::to_string(need + 1) + " columns");
    const double d = number(cells[cd], where);
    if (!(d > 0)) throw InputError(where + ": diameter must be positive");
    g.x.push_back(number(cells[cx], where));
    g.y.push_back(number(cells[cy], where));
    g.diameter.push_back(d);
  }
  if (g.x.empty()) throw InputError(path + ": no grains found");
  return g;
}

}  // namespace

GrainSet read_initial_state(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError("cannot open initial state " + path);
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();
  std::istringstream stream(text);
  const bool lammps = text.find("\nAtoms") != std::string::npos;
  return lammps ? read_lammps(stream, path) : read_csv(stream, path);
}

int remove_overlapping(GrainSet& grains, double cx, double cy, double diameter, double box_x,
                       double box_y, bool periodic_y) {
  GrainSet kept;
  kept.has_box = grains.has_box;
  kept.box_x = grains.box_x;
  kept.box_y = grains.box_y;
  int removed = 0;
  for (std::size_t i = 0; i < grains.x.size(); ++i) {
    const double dx = minimum_image(grains.x[i] - cx, box_x);
    const double dy = periodic_y ? minimum_image(grains.y[i] - cy, box_y) : grains.y[i] - cy;
    const double reach = 0.5 * (diameter + grains.diameter[i]);
    if (dx * dx + dy * dy < reach * reach) {
      ++removed;
      continue;
    }
    kept.x.push_back(grains.x[i]);
    kept.y.push_back(grains.y[i]);
    kept.diameter.push_back(grains.diameter[i]);
  }
  grains = std::move(kept);
  return removed;
}

}  // namespace dragsim
