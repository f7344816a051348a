// `dragsim events`: the contact-lifetime table against independent computations: the
// pairing against each pair's own begin/end sequence in the stream and against hand-built
// streams, the positions against a separate replay, the window against the whole table, the
// statistics against numpy, a truncated stream against its valid prefix, and bad inputs.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "checkpoint/checkpoint.hpp"
#include "checkpoint/scenario.hpp"
#include "engine/contact_list.hpp"
#include "replay/event_stream.hpp"
#include "tests/ci_scene.hpp"
#include "tests/test_util.hpp"

using dragsim_test::kBinary;
using dragsim_test::kDemo;
using dragsim_test::output_of;
using dragsim_test::sh;

namespace fs = std::filesystem;
using namespace dragsim;

namespace {

struct Row {
  std::uint32_t first = 0, second = 0;
  long begin = 0, end = 0, steps = 0;
  double tau = 0;
  std::string type, censored;
  double dx = 0, dy = 0, gap = 0, angle = 0;
};

std::vector<std::string> cells(const std::string& line) {
  std::vector<std::string> out;
  std::istringstream in(line);
  std::string c;
  while (std::getline(in, c, ',')) out.push_back(c);
  return out;
}

std::vector<Row> read_rows(const fs::path& csv) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "first,second,begin,end,lifetime_steps,lifetime_tau,pair_type,censored,dx,dy,surface_gap,angle_deg");
  std::vector<Row> rows;
  while (std::getline(in, line)) {
    const auto c = cells(line);
    EXPECT_EQ(c.size(), 12u) << line;
    if (c.size() != 12) break;
    Row r;
    r.first = static_cast<std::uint32_t>(std::stoul(c[0]));
    r.second = static_cast<std::uint32_t>(std::stoul(c[1]));
    r.begin = std::stol(c[2]);
    r.end = c[3] == "open" ? -1 : std::stol(c[3]);
    r.steps = std::stol(c[4]);
    r.tau = std::strtod(c[5].c_str(), nullptr);
    r.type = c[6];
    r.censored = c[7];
    r.dx = std::strtod(c[8].c_str(), nullptr);
    r.dy = std::strtod(c[9].c_str(), nullptr);
    r.gap = std::strtod(c[10].c_str(), nullptr);
    r.angle = std::strtod(c[11].c_str(), nullptr);
    rows.push_back(r);
  }
  return rows;
}

struct Change {
  long step;
  std::uint32_t first, second;
  bool begin;
  bool operator==(const Change& o) const {
    return step == o.step && first == o.first && second == o.second && begin == o.begin;
  }
};

std::vector<Change> read_changes(const fs::path& csv) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "step,first,second,kind");
  std::vector<Change> out;
  while (std::getline(in, line)) {
    const auto c = cells(line);
    out.push_back({std::stol(c[0]), static_cast<std::uint32_t>(std::stoul(c[1])),
                   static_cast<std::uint32_t>(std::stoul(c[2])), c[3] == "begin"});
  }
  return out;
}

std::vector<Change> stream_changes(const fs::path& stream, long* last_step = nullptr) {
  std::vector<Change> out;
  long last = -1;
  for (const Event& e : read_event_stream(stream.string()).events) {
    last = std::max(last, std::visit([](const auto& ev) { return static_cast<long>(ev.step); }, e));
    if (auto* b = std::get_if<ContactBegin>(&e)) out.push_back({b->step, b->first, b->second, true});
    if (auto* x = std::get_if<ContactEnd>(&e)) out.push_back({x->step, x->first, x->second, false});
  }
  if (last_step) *last_step = last;
  return out;
}

std::uint64_t bits(double v) {
  std::uint64_t b;
  std::memcpy(&b, &v, sizeof b);
  return b;
}

// The whole-stream table seen through the window [from, to], by the rule the command states:
// lifetimes with begin <= to and (end >= from or open); an end after `to` is open there.
std::vector<Row> through_window(const std::vector<Row>& all, long from, long to) {
  std::vector<Row> out;
  for (Row r : all) {
    if (r.begin > to || (r.end != -1 && r.end < from)) continue;
    if (r.end > to || r.end == -1) {
      const bool left = r.censored == "left" || r.censored == "both";
      r.end = -1;
      r.censored = left ? "both" : "right";
      r.steps = to + 1 - r.begin;
    }
    out.push_back(r);
  }
  return out;
}

void expect_same_rows(const std::vector<Row>& a, const std::vector<Row>& b, bool positions) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t k = 0; k < a.size(); ++k) {
    SCOPED_TRACE("row " + std::to_string(k));
    EXPECT_EQ(a[k].first, b[k].first);
    EXPECT_EQ(a[k].second, b[k].second);
    EXPECT_EQ(a[k].begin, b[k].begin);
    EXPECT_EQ(a[k].end, b[k].end);
    EXPECT_EQ(a[k].steps, b[k].steps);
    EXPECT_EQ(a[k].type, b[k].type);
    EXPECT_EQ(a[k].censored, b[k].censored);
    if (positions) {
      EXPECT_EQ(bits(a[k].dx), bits(b[k].dx));
      EXPECT_EQ(bits(a[k].dy), bits(b[k].dy));
    }
  }
}

nlohmann::json read_json(const fs::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

class ContactTable : public ::testing::Test {
 protected:
  // A small run with enough contact churn (about 2000 begins and 800 ends in 12000 steps) and
  // its whole table with positions, as CSV and as HDF5.
  static void SetUpTestSuite() {
    root_ = dragsim_test::fresh_dir("contact_table");
    run_ = root_ / "run";
    ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + run_.string() +
                 " --quiet --steps 12000" + dragsim_test::ci_scene_sets() + " --set tracer.force=1"
                 " --set output.checkpoint_every=3000"),
              0);
    ASSERT_EQ(sh(kBinary + " events " + run_.string() + " --out " + (root_ / "all/table.csv").string()), 0);
    ASSERT_EQ(sh(kBinary + " events " + run_.string() + " --out " + (root_ / "h5/table.h5").string()), 0);
  }
  static void TearDownTestSuite() { fs::remove_all(root_); }
  static fs::path stream() { return run_ / "events/events.dse"; }
  static fs::path root_, run_;
};
fs::path ContactTable::root_, ContactTable::run_;

}  // namespace

// Each pair's begins and ends, in stream order, must alternate begin, end, begin, ... and the
// table's rows of that pair must be exactly those begins each with the end after it (the
// last one open when the stream ends first). So every begin and end is in exactly one row.
// The counts also equal what `dragsim inspect` prints.
TEST_F(ContactTable, EveryChangeOfTheStreamIsInExactlyOneRow) {
  const std::vector<Row> rows = read_rows(root_ / "all/table.csv");
  long last = -1;
  const std::vector<Change> changes = stream_changes(stream(), &last);
  ASSERT_GT(changes.size(), 1500u);
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::vector<Change>> by_pair;
  for (const Change& c : changes) by_pair[{c.first, c.second}].push_back(c);
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::vector<Row>> rows_by_pair;
  for (const Row& r : rows) rows_by_pair[{r.first, r.second}].push_back(r);
  ASSERT_EQ(rows_by_pair.size(), by_pair.size());
  long recontacts = 0;
  for (const auto& [pair, seq] : by_pair) {
    const auto& prow = rows_by_pair[pair];
    ASSERT_EQ(prow.size(), (seq.size() + 1) / 2) << pair.first << "-" << pair.second;
    recontacts += prow.size() > 1;
    for (std::size_t k = 0; k < seq.size(); ++k) ASSERT_EQ(seq[k].begin, k % 2 == 0);
    for (std::size_t k = 0; k < prow.size(); ++k) {
      EXPECT_EQ(prow[k].begin, seq[2 * k].step);
      EXPECT_EQ(prow[k].end, 2 * k + 1 < seq.size() ? seq[2 * k + 1].step : -1);
      const long end = prow[k].end == -1 ? last + 1 : prow[k].end;
      EXPECT_EQ(prow[k].steps, end - prow[k].begin);
      const bool left = prow[k].begin == 0, right = prow[k].end == -1;
      EXPECT_EQ(prow[k].censored, left && right ? "both" : left ? "left" : right ? "right" : "none");
      const bool wall = pair.second >= kBottomWallId;
      EXPECT_EQ(prow[k].type, wall ? "grain-wall" : pair.first == 0 ? "grain-tracer" : "grain-grain");
    }
  }
  EXPECT_GT(recontacts, 50);  // re-contacts exercise the pairing
  // Rows come in the order of their begins.
  for (std::size_t k = 1; k < rows.size(); ++k) ASSERT_LE(rows[k - 1].begin, rows[k].begin);
  // The counts against `dragsim inspect`'s "contact begin N, end M".
  const std::string inspect = output_of(kBinary + " inspect " + stream().string());
  const auto at = inspect.find("contact begin ");
  ASSERT_NE(at, std::string::npos) << inspect;
  long begins = 0, ends = 0;
  ASSERT_EQ(std::sscanf(inspect.c_str() + at, "contact begin %ld, end %ld", &begins, &ends), 2);
  long closed = 0;
  for (const Row& r : rows) closed += r.end != -1;
  EXPECT_EQ(static_cast<long>(rows.size()), begins);
  EXPECT_EQ(closed, ends);
  const nlohmann::json j = read_json(root_ / "all/contacts.json");
  EXPECT_EQ(j["stream"]["contact_begins"], begins);
  EXPECT_EQ(j["stream"]["contact_ends"], ends);
  EXPECT_EQ(j["stream"]["tail"], "clean");
  // The change table is the stream's changes, in order.
  const std::vector<Change> table_changes = read_changes(root_ / "all/table_changes.csv");
  EXPECT_TRUE(table_changes == changes);
}

// Hand-built streams: opening contacts at the first step (left-censored), re-contact of one
// pair, a contact open at the end (right-censored) and one open throughout (both), a wall
// and the tracer; then a window through the same stream; then an inconsistent stream.
TEST_F(ContactTable, PairingOfHandBuiltStreams) {
  const fs::path dir = root_ / "hand";
  fs::create_directories(dir / "events");
  Scenario scenario;  // the defaults: a tracer (body 0), dt = 0.002
  std::ofstream(dir / "scenario.toml") << scenario.to_toml();
  auto write = [&](const std::vector<Event>& events) {
    EventWriter w((dir / "events/events.dse").string(), "test-fingerprint");
    for (const Event& e : events) w.add(e);
    w.flush();
  };
  write({ContactBegin{10, 0, 5}, ContactBegin{10, 3, 7}, ContactBegin{10, 4, kBottomWallId}, DigestEvent{10, 1},
         ContactEnd{12, 3, 7}, ContactBegin{14, 1, 2}, ContactBegin{15, 3, 7}, ContactEnd{18, 1, 2},
         ContactEnd{20, 3, 7}, ContactBegin{25, 3, 7}, ContactEnd{30, 4, kBottomWallId}, DigestEvent{40, 2}});
  int code = -1;
  std::string out = output_of(kBinary + " events " + dir.string() + " --no-positions --out " + (dir / "t.csv").string(), &code);
  ASSERT_EQ(code, 0) << out;
  auto row = [](std::uint32_t f, std::uint32_t s, long b, long e, long steps, const char* type, const char* cens) {
    Row r;
    r.first = f, r.second = s, r.begin = b, r.end = e, r.steps = steps, r.type = type, r.censored = cens;
    return r;
  };
  const std::vector<Row> expected = {
      row(0, 5, 10, -1, 31, "grain-tracer", "both"),           // open from the first step to the last (40)
      row(3, 7, 10, 12, 2, "grain-grain", "left"),             // an opening contact
      row(4, kBottomWallId, 10, 30, 20, "grain-wall", "left"),
      row(1, 2, 14, 18, 4, "grain-grain", "none"),
      row(3, 7, 15, 20, 5, "grain-grain", "none"),             // the pair again
      row(3, 7, 25, -1, 16, "grain-grain", "right"),           // and again, open at the end
  };
  std::vector<Row> got = read_rows(dir / "t.csv");
  expect_same_rows(got, expected, false);
  for (const Row& r : got) {
    EXPECT_TRUE(std::isnan(r.dx) && std::isnan(r.dy) && std::isnan(r.gap) && std::isnan(r.angle));
    EXPECT_EQ(r.tau, r.steps * 0.002);
  }
  EXPECT_EQ(read_changes(dir / "t_changes.csv").size(), 10u);
  nlohmann::json j = read_json(dir / "contacts.json");
  EXPECT_EQ(j["lifetimes"]["all"]["complete"], 2);
  EXPECT_EQ(j["lifetimes"]["all"]["steps"]["median"], 4.5);
  EXPECT_EQ(j["lifetimes"]["grain-wall"]["censored"]["left"], 1);
  EXPECT_EQ(j["window"]["from"], 10);
  EXPECT_EQ(j["window"]["to"], 40);

  // The window [18, 25], whose ends are change steps: (3,7) 10-12 ended before it; the wall
  // contact ends after it, so it is open there, and (3,7) from 25 begins on its last step.
  out = output_of(kBinary + " events " + dir.string() + " --no-positions --from 18 --to 25 --out " +
                      (dir / "w.csv").string(),
                  &code);
  ASSERT_EQ(code, 0) << out;
  const std::vector<Row> window = {row(0, 5, 10, -1, 16, "grain-tracer", "both"),
                                   row(4, kBottomWallId, 10, -1, 16, "grain-wall", "both"),
                                   row(1, 2, 14, 18, 4, "grain-grain", "none"), row(3, 7, 15, 20, 5, "grain-grain", "none"),
                                   row(3, 7, 25, -1, 1, "grain-grain", "right")};
  expect_same_rows(read_rows(dir / "w.csv"), window, false);
  EXPECT_TRUE(read_changes(dir / "w_changes.csv") ==
              (std::vector<Change>{{18, 1, 2, false}, {20, 3, 7, false}, {25, 3, 7, true}}));
  expect_same_rows(through_window(got, 18, 25), window, false);  // the rule the window test below uses

  // An end with no begin, and a begin of an open pair: warned about, counted, not fatal.
  write({ContactBegin{0, 1, 2}, ContactEnd{3, 5, 6}, ContactBegin{4, 1, 2}, ContactEnd{6, 1, 2}, DigestEvent{8, 3}});
  out = output_of(kBinary + " events " + dir.string() + " --no-positions --out " + (dir / "bad.csv").string(), &code);
  ASSERT_EQ(code, 0) << out;
  EXPECT_NE(out.find("without a begin"), std::string::npos) << out;
  expect_same_rows(read_rows(dir / "bad.csv"),
                   {row(1, 2, 0, 6, 6, "grain-grain", "left"), row(5, 6, -1, 3, 3, "grain-grain", "left")}, false);
  j = read_json(dir / "contacts.json");
  EXPECT_EQ(j["stream"]["ends_without_begin"], 1);
  EXPECT_EQ(j["stream"]["begins_of_open_pairs"], 1);

  // No contact changes at all: empty tables (zero-length HDF5 datasets), null statistics.
  write({DigestEvent{5, 1}, DigestEvent{9, 2}});
  out = output_of(kBinary + " events " + dir.string() + " --out " + (dir / "empty.h5").string(), &code);
  ASSERT_EQ(code, 0) << out;
  j = read_json(dir / "contacts.json");
  EXPECT_EQ(j["rows"], 0);
  EXPECT_TRUE(j["lifetimes"]["all"]["steps"]["median"].is_null());
  EXPECT_EQ(output_of("/usr/bin/python3 -c \"import h5py; f = h5py.File('" + (dir / "empty.h5").string() +
                      "'); print(f['lifetimes/begin'].shape, f['changes/kind'].shape)\""),
            "(0,) (0,)\n");
}

// The contact point at the begin step, recomputed here from a state that `dragsim replay`
// wrote: c = r_i + (R_i - delta/2) n for a pair (n from i to j), the body's foot on the plane
// for a wall, then c - r_tracer with the minimum image in x. The same operations as the
// command's in another order (c formed before the tracer is subtracted), so equal to round-off
// of coordinates of size 40 (ulp 7e-15): 1e-12.
TEST_F(ContactTable, PositionsEqualAnIndependentReplay) {
  const std::vector<Row> rows = read_rows(root_ / "all/table.csv");
  const Model model = Scenario::from_file((run_ / "scenario.toml").string()).model();
  // A few begin steps: the start, the first of each pair type after it, and one more.
  std::set<long> steps = {0};
  std::set<std::string> seen;
  for (const Row& r : rows)
    if (r.begin > 0 && seen.insert(r.type).second) steps.insert(r.begin);
  steps.insert(rows[rows.size() / 2].begin);
  ASSERT_GE(steps.size(), 4u);
  long checked = 0;
  for (long step : steps) {
    SCOPED_TRACE("step " + std::to_string(step));
    const fs::path state = root_ / ("state_" + std::to_string(step) + ".h5");
    ASSERT_EQ(sh(kBinary + " replay " + run_.string() + " --step " + std::to_string(step) + " --out " + state.string()), 0);
    const Checkpoint c = read_checkpoint(state.string());
    const Bodies& b = c.state.bodies;
    for (const Row& r : rows) {
      if (r.begin != step) continue;
      double cx, cy;
      if (r.second >= kBottomWallId) {
        cx = b.x[r.first];
        cy = r.second == kBottomWallId ? 0.0 : model.box_y;
      } else {
        const double ex = minimum_image(b.x[r.second] - b.x[r.first], model.box_x), ey = b.y[r.second] - b.y[r.first];
        const double dist = std::hypot(ex, ey);
        const double overlap = b.radius[r.first] + b.radius[r.second] - dist;
        ASSERT_GT(overlap, 0.0) << "a begin whose pair does not touch";
        cx = b.x[r.first] + (b.radius[r.first] - overlap / 2) * ex / dist;
        cy = b.y[r.first] + (b.radius[r.first] - overlap / 2) * ey / dist;
      }
      const double dx = minimum_image(cx - b.x[0], model.box_x), dy = cy - b.y[0];
      EXPECT_NEAR(r.dx, dx, 1e-12);
      EXPECT_NEAR(r.dy, dy, 1e-12);
      EXPECT_NEAR(r.gap, std::hypot(dx, dy) - b.radius[0], 1e-12);
      // The angle from -x, counter-clockwise: a point ahead of the tracer is at 0, one below
      // it (-y) at +90.
      EXPECT_NEAR(r.angle, std::atan2(-dy, -dx) * 180.0 / M_PI, 1e-9);
      if (r.type == "grain-tracer") {
        EXPECT_LT(std::fabs(r.gap), 1e-3);  // on the tracer's surface
      }
      ++checked;
    }
  }
  EXPECT_GT(checked, 100);  // the start's opening contacts and the others
}

// A window's rows are the whole table's through the window (begin <= K2 and end >= K1 or
// open; an end after K2 is open there), its changes those of the window; positions come for
// the rows that begin inside it, bitwise those of the whole pass, and NaN before it.
TEST_F(ContactTable, WindowRestrictsRows) {
  // Both ends on change steps, so that the boundaries count.
  const std::vector<Change> changes = read_changes(root_ / "all/table_changes.csv");
  auto change_at_or_after = [&](long step) {
    for (const Change& c : changes)
      if (c.step >= step) return c.step;
    return step;
  };
  const long from = change_at_or_after(4000), to = change_at_or_after(7000);
  const fs::path out = root_ / "window/table.csv";
  int code = -1;
  const std::string text = output_of(kBinary + " events " + run_.string() + " --from " + std::to_string(from) +
                                         " --to " + std::to_string(to) + " --out " + out.string(),
                                     &code);
  ASSERT_EQ(code, 0) << text;
  const std::vector<Row> all = read_rows(root_ / "all/table.csv");
  const std::vector<Row> got = read_rows(out);
  const std::vector<Row> expected = through_window(all, from, to);
  ASSERT_GT(expected.size(), 100u);
  ASSERT_LT(expected.size(), all.size());
  expect_same_rows(got, expected, false);
  long inside = 0;
  for (const Row& r : got) {
    if (r.begin >= from) {
      ++inside;
      const auto it = std::find_if(all.begin(), all.end(), [&](const Row& a) {
        return a.first == r.first && a.second == r.second && a.begin == r.begin;
      });
      ASSERT_NE(it, all.end());
      EXPECT_EQ(bits(r.dx), bits(it->dx));
      EXPECT_EQ(bits(r.dy), bits(it->dy));
    } else {
      EXPECT_TRUE(std::isnan(r.dx));
    }
  }
  EXPECT_GT(inside, 20);
  std::vector<Change> window_changes;
  for (const Change& c : changes)
    if (c.step >= from && c.step <= to) window_changes.push_back(c);
  EXPECT_TRUE(read_changes(root_ / "window/table_changes.csv") == window_changes);
  const nlohmann::json j = read_json(root_ / "window/contacts.json");
  EXPECT_EQ(j["window"]["from"], from);
  EXPECT_EQ(j["window"]["to"], to);
  EXPECT_EQ(j["rows"], got.size());
}

// contacts.json against numpy on the CSV: the per-type rows add up to the total, the censored
// counts and complete rows add up per class, mean, quartiles and the log-spaced histogram of
// the complete lifetimes per class (the "in front" class recomputed from the columns); and
// the HDF5 table holds the CSV's columns.
TEST_F(ContactTable, ContactsJsonAgreesWithNumpy) {
  const fs::path script = root_ / "check.py";
  std::ofstream(script) << R"(
import csv, json, math, sys
import numpy as np
import h5py
root = sys.argv[1]
rows = list(csv.DictReader(open(root + '/all/table.csv')))
j = json.load(open(root + '/all/contacts.json'))
L = j['lifetimes']
types = ['grain-grain', 'grain-tracer', 'grain-wall', 'tracer-wall']
assert sum(L[t]['rows'] for t in types) == L['all']['rows'] == len(rows) == j['rows'], 'type rows'
gap, ang = j['in_front']['max_surface_gap'], j['in_front']['max_angle_deg']
assert gap == 1.5 and ang == 90
classes = {'all': rows, 'in_front': [r for r in rows if r['pair_type'] in ('grain-grain', 'grain-tracer')
           and float(r['surface_gap']) <= gap and abs(float(r['angle_deg'])) <= ang]}
for t in types: classes[t] = [r for r in rows if r['pair_type'] == t]
assert len(classes['in_front']) > 20, len(classes['in_front'])
for name, members in classes.items():
    d = L[name]
    assert d['rows'] == len(members), name
    c = d['censored']
    assert d['complete'] + c['left'] + c['right'] + c['both'] == d['rows'], name
    for k in ('left', 'right', 'both'): assert c[k] == sum(r['censored'] == k for r in members), (name, k)
    x = np.array([int(r['lifetime_steps']) for r in members if r['censored'] == 'none'], dtype=float)
    assert d['complete'] == len(x), name
    if len(x) == 0:
        assert d['steps']['median'] is None, name
        continue
    for key, want in (('mean', x.mean()), ('median', np.median(x)), ('q1', np.percentile(x, 25)),
                      ('q3', np.percentile(x, 75)), ('min', x.min()), ('max', x.max())):
        assert abs(d['steps'][key] - want) <= 1e-9 * want, (name, key, d['steps'][key], want)
        assert abs(d['tau'][key] - want * j['dt']) <= 1e-9 * want * j['dt'], (name, key)
    edges = 10.0 ** (np.arange(len(d['histogram']['edges_steps'])) / 5.0)
    assert np.allclose(edges, d['histogram']['edges_steps'], rtol=1e-15), name
    assert edges[-1] > x.max() and edges[-2] <= x.max(), name
    counts, _ = np.histogram(x, bins=edges)
    assert list(counts) == d['histogram']['counts'], (name, list(counts), d['histogram']['counts'])
f = h5py.File(root + '/h5/table.h5', 'r')
g = f['lifetimes']
assert list(g['first'][:]) == [int(r['first']) for r in rows]
assert list(g['end'][:]) == [-1 if r['end'] == 'open' else int(r['end']) for r in rows]
names = {v: k for k, v in h5py.check_enum_dtype(g['pair_type'].dtype).items()}
assert [names[v] for v in g['pair_type'][:]] == [r['pair_type'] for r in rows]
names = {v: k for k, v in h5py.check_enum_dtype(g['censored'].dtype).items()}
assert [names[v] for v in g['censored'][:]] == [r['censored'] for r in rows]
assert all(float(r['dx']) == v for r, v in zip(rows, g['dx'][:]))
ch = list(csv.DictReader(open(root + '/all/table_changes.csv')))
names = {v: k for k, v in h5py.check_enum_dtype(f['changes/kind'].dtype).items()}
assert [names[v] for v in f['changes/kind'][:]] == [r['kind'] for r in ch]
assert list(f['changes/step'][:]) == [int(r['step']) for r in ch]
print('OK', len(rows), len(classes['in_front']))
)";
  int code = -1;
  const std::string out = output_of("/usr/bin/python3 " + script.string() + " " + root_.string(), &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_EQ(out.substr(0, 3), "OK ") << out;
}

// A stream cut short (a run killed mid-write) gives the table of its valid prefix: the whole
// table through the window [first, the prefix's last step], said on stderr and in contacts.json.
TEST_F(ContactTable, TruncatedStreamGivesItsValidPrefix) {
  const fs::path cut = root_ / "cut";
  fs::create_directories(cut / "events");
  fs::copy_file(run_ / "scenario.toml", cut / "scenario.toml");
  fs::copy_file(run_ / "run.json", cut / "run.json");
  fs::copy_file(stream(), cut / "events/events.dse");
  fs::resize_file(cut / "events/events.dse", fs::file_size(stream()) * 3 / 5);
  long last = -1;
  const std::vector<Change> prefix = stream_changes(cut / "events/events.dse", &last);
  ASSERT_GT(last, 0);
  ASSERT_LT(last, 12000);
  int code = -1;
  const std::string out =
      output_of(kBinary + " events " + cut.string() + " --no-positions --out " + (cut / "t.csv").string(), &code);
  ASSERT_EQ(code, 0) << out;
  EXPECT_NE(out.find("truncated"), std::string::npos) << out;
  EXPECT_NE(out.find("valid prefix"), std::string::npos) << out;
  expect_same_rows(read_rows(cut / "t.csv"), through_window(read_rows(root_ / "all/table.csv"), 0, last), false);
  EXPECT_TRUE(read_changes(cut / "t_changes.csv") == prefix);
  const nlohmann::json j = read_json(cut / "contacts.json");
  EXPECT_EQ(j["stream"]["tail"], "truncated");
  EXPECT_EQ(j["stream"]["last_step"], last);
  EXPECT_LT(j["stream"]["valid_bytes"].get<long>(), j["stream"]["file_bytes"].get<long>());
  // A window past the prefix is refused with the prefix's range.
  const std::string beyond = output_of(kBinary + " events " + cut.string() + " --no-positions --to 11000 --out " +
                                           (cut / "u.csv").string(),
                                       &code);
  EXPECT_EQ(code, 2) << beyond;
  EXPECT_NE(beyond.find("holds steps 0 to " + std::to_string(last)), std::string::npos) << beyond;
  EXPECT_NE(beyond.find("truncated"), std::string::npos) << beyond;
}

// Bad input exits 2 with a message that names it.
TEST_F(ContactTable, BadInputsExitTwoNamingTheProblem) {
  const fs::path quiet = root_ / "no_events";
  ASSERT_EQ(sh(kBinary + " run " + kDemo + " --out " + quiet.string() +
               " --quiet --steps 0 --set box.lx=20 --set box.ly=20 --set tracer.diameter=4 --set output.events=false"),
            0);
  const std::string out = (root_ / "bad/t.csv").string();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {quiet.string() + " --out " + out, "has no contact-event stream"},
      {quiet.string() + " --out " + out, "output.events = false"},
      {(root_ / "nowhere").string() + " --out " + out, "does not exist"},
      {run_.string() + " --out " + (root_ / "bad/t.txt").string(), "unknown extension '.txt'"},
      {run_.string() + " --from 500 --to 100 --out " + out, "bad window"},
      {run_.string() + " --to 20000 --out " + out, "holds steps 0 to 12000"},
  };
  for (const auto& [args, message] : cases) {
    int code = -1;
    const std::string text = output_of(kBinary + " events " + args, &code);
    EXPECT_EQ(code, 2) << args << "\n" << text;
    EXPECT_NE(text.find(message), std::string::npos) << args << "\n" << text;
  }
  EXPECT_FALSE(fs::exists(root_ / "bad"));  // nothing written for bad input
}
