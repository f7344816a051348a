// --initial: the LAMMPS data (atom_style sphere) and CSV readers, refusal of malformed files
// naming the file, removal of grains overlapping the tracer (periodic x), and CLI runs
// from an initial state.
#include "checkpoint/errors.hpp"
#include "tools/src/initial_state.hpp"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "tests/test_util.hpp"

using dragsim_test::kDemo;
using dragsim_test::slurp;

namespace dragsim {
namespace {

namespace fs = std::filesystem;


#define EXPECT_CONTAINS(haystack, needle) \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) << "'" << (haystack) << "' lacks '" << (needle) << "'"

class InitialState : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "dragsim_initial_XXXXXX").string();
    ASSERT_NE(mkdtemp(tmpl.data()), nullptr);
    dir = tmpl;
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
  std::string write(const std::string& name, const std::string& text) const {
    std::ofstream(dir / name) << text;
    return (dir / name).string();
  }
  // Expects read_initial_state(path) to throw InputError; returns the message.
  static std::string input_error(const std::string& path) {
    try {
      read_initial_state(path);
    } catch (const InputError& e) {
      return e.what();
    }
    ADD_FAILURE() << "no InputError for " << path;
    return "";
  }
  fs::path dir;
};

// A LAMMPS data file: the title line (always skipped by LAMMPS, here one that looks like a
// header), counts, box (origin at -15, -10), atoms out of id order, one with image flags,
// then a Velocities section.
const char* kLammps =
    "dragsim atoms for a test, 3 atoms\n"
    "\n"
    "3 atoms\n"
    "2 atom types\n"
    "\n"
    "-15.0 15.0 xlo xhi\n"
    "-10.0 10.0 ylo yhi\n"
    "-0.5 0.5 zlo zhi\n"
    "\n"
    "Atoms # sphere\n"
    "\n"
    "3 2 1.4 1.0 5.0 -5.0 0.0\n"
    "1 1 1.0 1.0 -10.0 2.5 0.0 0 0 0\n"
    "2 1 1.0 1.0 0.0 0.0 0.0\n"
    "\n"
    "Velocities\n"
    "\n"
    "1 0 0 0 0 0 0\n"
    "2 0 0 0 0 0 0\n"
    "3 0 0 0 0 0 0\n";

// Parses a LAMMPS data file: rows sorted by id, positions shifted so the box starts at 0
// (exact: the coordinates are small binary fractions), box lengths from xlo/xhi, ylo/yhi.
TEST_F(InitialState, ReadsLammpsData) {
  const GrainSet g = read_initial_state(write("bed.data", kLammps));
  ASSERT_EQ(g.x.size(), 3u);
  EXPECT_TRUE(g.has_box);
  EXPECT_EQ(g.box_x, 30.0);
  EXPECT_EQ(g.box_y, 20.0);
  EXPECT_EQ(g.x, (std::vector<double>{5.0, 15.0, 20.0}));  // ids 1, 2, 3
  EXPECT_EQ(g.y, (std::vector<double>{12.5, 10.0, 5.0}));
  EXPECT_EQ(g.diameter, (std::vector<double>{1.0, 1.0, 1.4}));
}

// Parses a CSV with columns x, y, diameter in any order, with comments and blank lines; no box.
TEST_F(InitialState, ReadsCsv) {
  const GrainSet g = read_initial_state(write("bed.csv", "# grains\ndiameter, x, y\n1.0, 2.5, 3.5\n\n1.4,10,4\n"));
  EXPECT_FALSE(g.has_box);
  EXPECT_EQ(g.x, (std::vector<double>{2.5, 10.0}));
  EXPECT_EQ(g.y, (std::vector<double>{3.5, 4.0}));
  EXPECT_EQ(g.diameter, (std::vector<double>{1.0, 1.4}));
}

// A data file with fewer Atoms rows than its "N atoms" header is refused, naming the file.
TEST_F(InitialState, TruncatedLammpsRefused) {
  std::string text = kLammps;
  text = text.substr(0, text.find("2 1 1.0 1.0 0.0"));  // drop the third row and the rest
  const std::string f = write("short.data", text);
  const std::string msg = input_error(f);
  EXPECT_CONTAINS(msg, f);
  EXPECT_CONTAINS(msg, "3 atoms");
}

// A data file whose rows stop at a new section before N atoms is refused, naming the file.
TEST_F(InitialState, SectionBeforeAllAtomsRefused) {
  std::string text = kLammps;
  text.erase(text.find("2 1 1.0 1.0 0.0"), std::string("2 1 1.0 1.0 0.0 0.0 0.0\n").size());
  const std::string f = write("gap.data", text);
  EXPECT_CONTAINS(input_error(f), f);
}

// A non-number field is refused naming the file and line (LAMMPS: line 13 here; CSV: line 3).
TEST_F(InitialState, NonNumberFieldRefused) {
  std::string text = kLammps;
  text.replace(text.find("-10.0 2.5"), 5, "abc");
  const std::string f = write("nan.data", text);
  const std::string msg = input_error(f);
  EXPECT_CONTAINS(msg, f + ":13");
  EXPECT_CONTAINS(msg, "abc");
  const std::string c = write("nan.csv", "x,y,diameter\n1,2,1\n1,two,1\n");
  EXPECT_CONTAINS(input_error(c), c + ":3");
}

// Other malformed input is refused naming the file: a non-sphere Atoms style (its hint is a
// comment), short rows, a CSV
// without the needed columns, a non-positive diameter, an empty CSV, a missing file.
TEST_F(InitialState, MalformedInputRefused) {
  std::string style = kLammps;
  style.replace(style.find("Atoms # sphere"), 14, "Atoms # atomic");
  const std::string f1 = write("style.data", style);
  const std::string msg = input_error(f1);
  EXPECT_CONTAINS(msg, f1);
  EXPECT_CONTAINS(msg, "sphere");
  std::string short_row = kLammps;
  short_row.replace(short_row.find("2 1 1.0 1.0 0.0 0.0 0.0"), 23, "2 1 0.0 0.0");
  const std::string f2 = write("row.data", short_row);
  EXPECT_CONTAINS(input_error(f2), f2);
  const std::string f3 = write("cols.csv", "x,y,r\n1,2,0.5\n");
  EXPECT_CONTAINS(input_error(f3), f3);
  const std::string f4 = write("zero.csv", "x,y,diameter\n1,2,0\n");
  EXPECT_CONTAINS(input_error(f4), f4);
  const std::string f5 = write("empty.csv", "x,y,diameter\n");
  EXPECT_CONTAINS(input_error(f5), f5);
  EXPECT_CONTAINS(input_error((dir / "missing.csv").string()), "missing.csv");
}

// remove_overlapping removes exactly the grains whose centre is closer than (D + d_i)/2 to the
// tracer's; a grain exactly at contact distance (2.5, exact in binary) is kept (strict <).
TEST_F(InitialState, RemovesExactlyOverlappingGrains) {
  GrainSet g;
  auto add = [&](double x, double y, double d) {
    g.x.push_back(x);
    g.y.push_back(y);
    g.diameter.push_back(d);
  };
  add(17.9, 10.0, 1.0);  // 0: distance 2.9 > 2.5, kept
  add(17.4, 10.0, 1.0);  // 1: 2.4 < 2.5, removed
  add(17.5, 10.0, 1.0);  // 2: exactly touching, kept
  add(15.0, 12.6, 1.4);  // 3: 2.6 < 2.7 (large grain), removed
  add(15.0, 12.8, 1.4);  // 4: 2.8 > 2.7, kept
  add(15.0, 10.0, 1.0);  // 5: at the centre, removed
  add(13.0, 8.5, 1.0);   // 6: sqrt(4 + 2.25) = 2.5 exactly (both axes): kept
  EXPECT_EQ(remove_overlapping(g, 15.0, 10.0, 4.0, 30.0, 20.0, false), 3);
  EXPECT_EQ(g.x, (std::vector<double>{17.9, 17.5, 15.0, 13.0}));
  EXPECT_EQ(g.y, (std::vector<double>{10.0, 10.0, 12.8, 8.5}));
  EXPECT_EQ(g.diameter, (std::vector<double>{1.0, 1.0, 1.4, 1.0}));
}

// Removal uses the periodic minimum image in x always, and in y only when y is periodic.
TEST_F(InitialState, RemovalIsPeriodicInX) {
  GrainSet g;
  auto add = [&](double x, double y) {
    g.x.push_back(x);
    g.y.push_back(y);
    g.diameter.push_back(1.0);
  };
  add(29.0, 10.0);  // tracer at x = 1: across the boundary, 2.0 away: removed
  add(28.0, 10.0);  // 3.0 away across the boundary: kept
  add(14.0, 10.0);  // far: kept
  add(1.0, 19.0);   // 9 away in y from (1, 10): kept
  GrainSet h = g, k = g;
  EXPECT_EQ(remove_overlapping(g, 1.0, 10.0, 4.0, 30.0, 20.0, false), 1);
  EXPECT_EQ(g.x, (std::vector<double>{28.0, 14.0, 1.0}));
  // Tracer at (1, 1): the grain at y = 19 is 2 away across a periodic y boundary (removed),
  // 18 away between walls (kept).
  EXPECT_EQ(remove_overlapping(h, 1.0, 1.0, 4.0, 30.0, 20.0, true), 1);
  EXPECT_EQ(h.y, (std::vector<double>{10.0, 10.0, 10.0}));
  EXPECT_EQ(remove_overlapping(k, 1.0, 1.0, 4.0, 30.0, 20.0, false), 0);
  // Across the other side: tracer at x = 29.5, a grain at x = 0.5 is 1.0 away: removed.
  GrainSet m;
  m.x = {0.5, 26.0};
  m.y = {10.0, 10.0};
  m.diameter = {1.0, 1.0};
  EXPECT_EQ(remove_overlapping(m, 29.5, 10.0, 4.0, 30.0, 20.0, false), 1);
  EXPECT_EQ(m.x, (std::vector<double>{26.0}));
}

// --- CLI runs from an initial state -------------------------------------------------------

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

struct Result {
  int code = -1;
  std::string err;
};

Result dragsim(const std::vector<std::string>& args, const fs::path& scratch) {
  const fs::path err = scratch / "stderr.txt";
  std::string cmd = fs::exists("/usr/bin/timeout") ? "/usr/bin/timeout 120 " : "";
  cmd += quote(DRAGSIM_BINARY);
  for (const std::string& a : args) cmd += " " + quote(a);
  cmd += " >/dev/null 2>" + quote(err.string()) + " </dev/null";
  const int status = std::system(cmd.c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, slurp(err)};
}

std::vector<std::string> tiny_initial_run(const fs::path& out, const std::string& initial) {
  return {"run", kDemo, "--out", out.string(), "--initial", initial, "--set", "box.lx=30", "--set", "box.ly=20",
          "--set", "tracer.diameter=4", "--steps", "100"};
}

// A loose grid of d = 1 grains (spacing 1.5) filling 30 x 20 between the walls; returns how
// many overlap a D = 4 tracer at the box centre (15, 10) by the (D + d)/2 rule.
int write_grid_csv(const fs::path& path) {
  std::ofstream out(path);
  out << "x,y,diameter\n";
  int overlapping = 0;
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 13; ++j) {
      const double x = 0.75 + 1.5 * i, y = 1.0 + 1.5 * j;
      out << x << "," << y << ",1\n";
      if (std::hypot(x - 15.0, y - 10.0) < 2.5) ++overlapping;
    }
  return overlapping;
}

// A run from a CSV exits 0 and reports (log, stderr, summary) how many grains it removed.
TEST_F(InitialState, CliRunFromCsvReportsRemoved) {
  const fs::path csv = dir / "grid.csv";
  const int expected = write_grid_csv(csv);
  ASSERT_GT(expected, 0);
  const fs::path out = dir / "out";
  const Result r = dragsim(tiny_initial_run(out, csv.string()), dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string line = "removed " + std::to_string(expected) + " grains";
  EXPECT_CONTAINS(slurp(out / "log.txt"), line);
  EXPECT_CONTAINS(r.err, line);
  const auto s = nlohmann::json::parse(slurp(out / "summary.json"));
  EXPECT_EQ(s.at("initial_state").at("removed_by_tracer").get<int>(), expected);
  EXPECT_EQ(s.at("grains").get<int>(), 20 * 13 - expected);
  EXPECT_EQ(s.at("steps").get<long>(), 100);
}

// A LAMMPS data file whose box matches the scenario runs (exit 0); one whose box differs exits 2
// naming the file and the box.
TEST_F(InitialState, CliLammpsBoxMustMatch) {
  const std::string ok = write("ok.data", kLammps);  // 30 x 20; atom 2 sits on the tracer
  const Result a = dragsim(tiny_initial_run(dir / "ok", ok), dir);
  ASSERT_EQ(a.code, 0) << a.err;
  EXPECT_CONTAINS(slurp(dir / "ok" / "log.txt"), "removed 1 grains");
  std::string wide = kLammps;
  wide.replace(wide.find("-15.0 15.0 xlo"), 14, "-20.0 20.0 xlo");
  const std::string bad = write("wide.data", wide);
  const Result b = dragsim(tiny_initial_run(dir / "bad", bad), dir);
  EXPECT_EQ(b.code, 2);
  EXPECT_CONTAINS(b.err, bad);
  EXPECT_CONTAINS(b.err, "box");
}

// A malformed --initial file exits 2 (bad input), naming the file; so does a grain outside the walls.
TEST_F(InitialState, CliMalformedInitialExitsTwo) {
  const std::string bad = write("bad.csv", "x,y,diameter\n1,2\n");
  const Result r = dragsim(tiny_initial_run(dir / "out", bad), dir);
  EXPECT_EQ(r.code, 2);
  EXPECT_CONTAINS(r.err, bad);
  // A grain beyond the walls (y = 25 in a box 20 high) is bad input too.
  const std::string outside = write("outside.csv", "x,y,diameter\n3,5,1\n3,25,1\n");
  const Result o = dragsim(tiny_initial_run(dir / "out2", outside), dir);
  EXPECT_EQ(o.code, 2);
  EXPECT_CONTAINS(o.err, "outside the walls");
}

}  // namespace
}  // namespace dragsim
