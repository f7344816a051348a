// The contact-event table (contact_table.hpp): pairing from the stream alone, positions
// from one replay pass over the begin steps.
#include "replay/contact_table.hpp"

#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "checkpoint/atomic_file.hpp"
#include "checkpoint/errors.hpp"
#include "checkpoint/run_directory.hpp"
#include "checkpoint/scenario.hpp"
#include "replay/h5_dataset.hpp"
#include "replay/observer.hpp"
#include "replay/progress_line.hpp"
#include "replay/replay.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

// The contact point of a row in the state `sim` (at its begin step), from the tracer centre:
// for a pair, the middle of the overlap on the line of centres (R_i - delta/2 from i, the
// point `dragsim fields` uses; on the tracer's surface for a grain on the tracer); for a
// wall, the body's foot on the wall's plane.
void place(const Simulation& sim, ContactLifetime& row) {
  const Bodies& b = sim.bodies();
  const Model& m = sim.model();
  double cx, cy;
  if (row.second == kBottomWallId || row.second == kTopWallId) {
    cx = minimum_image(b.x[row.first] - b.x[0], m.box_x);
    cy = (row.second == kBottomWallId ? 0.0 : m.box_y) - b.y[0];
  } else {
    double ox, oy, dx, dy;
    sim.separation(row.first, 0, ox, oy);           // r_i - r_tracer
    sim.separation(row.second, row.first, dx, dy);  // r_j - r_i
    const double r = std::sqrt(dx * dx + dy * dy);
    const double along = b.radius[row.first] - 0.5 * (b.radius[row.first] + b.radius[row.second] - r);
    cx = minimum_image(ox + along * dx / r, m.box_x);
    cy = oy + along * dy / r;
    if (!m.has_walls()) cy = minimum_image(cy, m.box_y);
  }
  row.dx = cx;
  row.dy = cy;
  row.surface_gap = std::sqrt(cx * cx + cy * cy) - b.radius[0];
  // Counter-clockwise from the drive direction -x: atan2 of (-x) x c and (-x) . c.
  double angle = std::atan2(-cy, -cx) * (180.0 / M_PI);
  if (angle <= -180.0) angle = 180.0;
  row.angle_deg = angle + 0.0;  // no -0
}

// Wants exactly the begin steps of the rows it places.
class BeginObserver : public Observer {
 public:
  BeginObserver(std::vector<ContactLifetime>& rows, std::map<long, std::vector<std::size_t>> at)
      : rows_(rows), at_(std::move(at)), progress_("contact positions", static_cast<long>(at_.size())) {}
  long next_step(long now) const override {
    const auto it = at_.lower_bound(now);
    return it == at_.end() ? kNoStep : it->first;
  }
  void observe(const std::string&, const Simulation& sim) override {
    for (std::size_t k : at_.at(sim.step_count())) place(sim, rows_[k]);
    progress_.update(++done_, "step " + std::to_string(sim.step_count()));
  }
  void end_run(const std::string&) override { progress_.finish(); }

 private:
  std::vector<ContactLifetime>& rows_;
  std::map<long, std::vector<std::size_t>> at_;
  ProgressLine progress_;
  long done_ = 0;
};

// The rows' positions at their begin steps inside [from, to]: the stream's first step from
// its checkpoint (the opening contacts; a window cannot replay to a run's step 0), the rest
// in one replay pass from the first of those steps to the last.
void place_rows(const std::string& dir, std::vector<ContactLifetime>& rows, long first_step, long from, long to,
                int threads) {
  std::vector<std::size_t> opening;
  std::map<long, std::vector<std::size_t>> at;
  for (std::size_t k = 0; k < rows.size(); ++k) {
    const long b = rows[k].begin;
    if (b < from || b > to) continue;
    (b == first_step ? opening : at[b]).push_back(k);
  }
  if (!opening.empty()) {
    const ReplayedState r = replay_to(dir, first_step, threads, false);
    for (std::size_t k : opening) place(r.sim, rows[k]);
  }
  if (at.empty()) return;
  const long pass_from = at.begin()->first, pass_to = at.rbegin()->first;
  BeginObserver observer(rows, std::move(at));
  replay_pass({dir}, pass_from, pass_to, threads, {&observer});
}

nlohmann::ordered_json distribution_json(const LifetimeDistribution& d, double dt) {
  nlohmann::ordered_json j;
  j["rows"] = d.rows;
  j["complete"] = d.complete;
  j["censored"] = {{"left", d.left}, {"right", d.right}, {"both", d.both}};
  auto numbers = [&](double scale) {
    nlohmann::ordered_json n;
    const bool any = d.complete > 0;
    n["mean"] = d.mean * scale;  // NaN (null) without complete rows
    n["median"] = d.median * scale;
    n["q1"] = d.q1 * scale;
    n["q3"] = d.q3 * scale;
    n["min"] = any ? nlohmann::ordered_json(d.min * scale) : nlohmann::ordered_json(nullptr);
    n["max"] = any ? nlohmann::ordered_json(d.max * scale) : nlohmann::ordered_json(nullptr);
    return n;
  };
  j["steps"] = numbers(1.0);
  j["tau"] = numbers(dt);
  nlohmann::ordered_json h;
  h["per_decade"] = 5;
  h["edges_steps"] = d.edges;
  std::vector<double> edges_tau;
  for (double e : d.edges) edges_tau.push_back(e * dt);
  h["edges_tau"] = edges_tau;
  h["counts"] = d.counts;
  h["under_first_edge"] = d.under;
  j["histogram"] = h;
  return j;
}

template <class T>
void h5_column(hid_t file, const std::string& name, const std::vector<T>& v, hid_t type, const std::string& path) {
  write_h5_dataset(file, name.c_str(), type, v.data(), {static_cast<hsize_t>(v.size())}, path);
}

void h5_group(hid_t file, const char* name, const std::string& path) {
  const hid_t create = H5Pcreate(H5P_GROUP_CREATE);
  H5Pset_obj_track_times(create, false);  // no timestamps: the same table gives the same bytes
  const hid_t group = H5Gcreate2(file, name, H5P_DEFAULT, create, H5P_DEFAULT);
  H5Pclose(create);
  if (group < 0) throw RunFailure("cannot create group " + std::string(name) + " in " + path);
  H5Gclose(group);
}

// An HDF5 enum over uint8 (h5py reads it as uint8 with the names in its dtype).
class H5Enum {
 public:
  explicit H5Enum(const std::vector<const char*>& names) : id_(H5Tenum_create(H5T_NATIVE_UINT8)) {
    for (std::size_t k = 0; k < names.size(); ++k) {
      const auto value = static_cast<std::uint8_t>(k);
      H5Tenum_insert(id_, names[k], &value);
    }
  }
  ~H5Enum() { H5Tclose(id_); }
  H5Enum(const H5Enum&) = delete;
  H5Enum& operator=(const H5Enum&) = delete;
  hid_t id() const { return id_; }

 private:
  hid_t id_;
};

void write_h5(const fs::path& out, const std::vector<ContactLifetime>& rows, const std::vector<ContactChangeRow>& changes,
              double dt) {
  const std::string path = out.string();
  std::vector<std::uint32_t> first, second;
  std::vector<std::int64_t> begin, end, steps;
  std::vector<double> tau, dx, dy, gap, angle;
  std::vector<std::uint8_t> type, censored;
  for (const ContactLifetime& r : rows) {
    first.push_back(r.first);
    second.push_back(r.second);
    begin.push_back(r.begin);
    end.push_back(r.end);
    steps.push_back(r.lifetime_steps);
    tau.push_back(static_cast<double>(r.lifetime_steps) * dt);
    type.push_back(static_cast<std::uint8_t>(r.type));
    censored.push_back(static_cast<std::uint8_t>(r.censored));
    dx.push_back(r.dx);
    dy.push_back(r.dy);
    gap.push_back(r.surface_gap);
    angle.push_back(r.angle_deg);
  }
  std::vector<std::int64_t> c_step;
  std::vector<std::uint32_t> c_first, c_second;
  std::vector<std::uint8_t> c_kind;
  for (const ContactChangeRow& c : changes) {
    c_step.push_back(c.step);
    c_first.push_back(c.first);
    c_second.push_back(c.second);
    c_kind.push_back(c.begin ? 1 : 0);
  }
  write_file_atomically(out, [&](const std::string& tmp) {
    H5OutputFile file(tmp, path);
    const hid_t f = file.id();
    const H5Enum pair_types({"grain-grain", "grain-tracer", "grain-wall", "tracer-wall"});
    const H5Enum censorings({"none", "left", "right", "both"});
    const H5Enum kinds({"end", "begin"});
    h5_group(f, "lifetimes", path);
    h5_column(f, "lifetimes/first", first, H5T_NATIVE_UINT32, path);
    h5_column(f, "lifetimes/second", second, H5T_NATIVE_UINT32, path);
    h5_column(f, "lifetimes/begin", begin, H5T_NATIVE_INT64, path);
    h5_column(f, "lifetimes/end", end, H5T_NATIVE_INT64, path);
    h5_column(f, "lifetimes/lifetime_steps", steps, H5T_NATIVE_INT64, path);
    h5_column(f, "lifetimes/lifetime_tau", tau, H5T_NATIVE_DOUBLE, path);
    h5_column(f, "lifetimes/pair_type", type, pair_types.id(), path);
    h5_column(f, "lifetimes/censored", censored, censorings.id(), path);
    h5_column(f, "lifetimes/dx", dx, H5T_NATIVE_DOUBLE, path);
    h5_column(f, "lifetimes/dy", dy, H5T_NATIVE_DOUBLE, path);
    h5_column(f, "lifetimes/surface_gap", gap, H5T_NATIVE_DOUBLE, path);
    h5_column(f, "lifetimes/angle_deg", angle, H5T_NATIVE_DOUBLE, path);
    h5_group(f, "changes", path);
    h5_column(f, "changes/step", c_step, H5T_NATIVE_INT64, path);
    h5_column(f, "changes/first", c_first, H5T_NATIVE_UINT32, path);
    h5_column(f, "changes/second", c_second, H5T_NATIVE_UINT32, path);
    h5_column(f, "changes/kind", c_kind, kinds.id(), path);
    file.close();
  });
}

void write_csv(const fs::path& out, const fs::path& changes_out, const std::vector<ContactLifetime>& rows,
               const std::vector<ContactChangeRow>& changes, double dt) {
  std::ostringstream t;
  t.precision(17);
  t << "first,second,begin,end,lifetime_steps,lifetime_tau,pair_type,censored,dx,dy,surface_gap,angle_deg\n";
  for (const ContactLifetime& r : rows) {
    t << r.first << ',' << r.second << ',' << r.begin << ',';
    if (r.end == kOpenEnd)
      t << "open";
    else
      t << r.end;
    t << ',' << r.lifetime_steps << ',' << static_cast<double>(r.lifetime_steps) * dt << ',' << pair_type_name(r.type)
      << ',' << censoring_name(r.censored) << ',' << r.dx << ',' << r.dy << ',' << r.surface_gap << ',' << r.angle_deg
      << '\n';
  }
  write_file_atomically(out, t.str());
  std::ostringstream c;
  c << "step,first,second,kind\n";
  for (const ContactChangeRow& r : changes)
    c << r.step << ',' << r.first << ',' << r.second << ',' << (r.begin ? "begin" : "end") << '\n';
  write_file_atomically(changes_out, c.str());
}

}  // namespace

int events_command(const EventsOptions& o) {
  const RunDirectory run(o.dir);
  if (!fs::is_directory(run.root())) throw InputError("run directory " + o.dir + " does not exist");
  const fs::path out(o.out);
  const std::string ext = out.extension().string();
  if (ext != ".h5" && ext != ".csv")
    throw InputError("--out " + o.out + ": unknown extension '" + ext + "' (give FILE.h5 or FILE.csv)");
  if (o.from >= 0 && o.to >= 0 && o.to < o.from)
    throw InputError("bad window: --to " + std::to_string(o.to) + " is before --from " + std::to_string(o.from));
  if (!(o.front_gap >= 0.0)) throw InputError("--front-distance must be >= 0 (got " + std::to_string(o.front_gap) + ")");
  if (!fs::exists(run.scenario())) throw InputError(run.scenario().string() + " is missing: not a run directory");
  const Scenario scenario = Scenario::from_file(run.scenario().string());
  const fs::path stream = run.events();
  if (!fs::exists(stream))
    throw InputError(o.dir + " has no contact-event stream: " + stream.string() + " is missing" +
                     (scenario.boolean("output.events") ? "" : " (the run was made with output.events = false)"));
  const double dt = scenario.model().dt;
  const bool has_tracer = scenario.real("tracer.diameter") > 0.0;

  // Pairing reads the stream from its start whatever the window: a contact open at the
  // window's start began before it.
  const long from = o.from >= 0 ? o.from : std::numeric_limits<long>::min();
  const long to = o.to >= 0 ? o.to : std::numeric_limits<long>::max();
  ContactPairing pairing(from, to, has_tracer);
  const StreamContents s = scan_event_stream(stream.string(), [&](Event&& e) { pairing.add(e); });
  if (pairing.first_step() == kOpenEnd)
    throw InputError(stream.string() + " holds no events" + (s.tail == StreamTail::clean ? "" : " (" + s.problem + ")"));
  const long first = pairing.first_step(), last = pairing.last_seen_step();
  const std::string damaged = s.tail == StreamTail::clean
                                  ? ""
                                  : std::string(" (its tail is ") + stream_tail_name(s.tail) + ": the valid prefix ends there)";
  if (s.tail != StreamTail::clean)
    std::fprintf(stderr,
                 "dragsim events: warning: %s is %s after %llu of %llu bytes (%s); the table holds its valid prefix, "
                 "steps %ld to %ld\n",
                 stream.c_str(), stream_tail_name(s.tail), static_cast<unsigned long long>(s.valid_bytes),
                 static_cast<unsigned long long>(s.file_bytes), s.problem.c_str(), first, last);
  const long w_from = o.from >= 0 ? o.from : first, w_to = o.to >= 0 ? o.to : last;
  if (w_from < first || w_to > last || w_to < w_from)
    throw InputError("bad window [" + std::to_string(w_from) + ", " + std::to_string(w_to) + "]: the stream " +
                     stream.string() + " holds steps " + std::to_string(first) + " to " + std::to_string(last) + damaged);
  std::vector<ContactLifetime> rows = pairing.finish(last);
  if (pairing.unmatched_ends() || pairing.repeated_begins())
    std::fprintf(stderr,
                 "dragsim events: warning: %s has %ld contact ends without a begin and %ld begins of open pairs (an "
                 "inconsistent stream): ends without a begin are left-censored rows with begin -1\n",
                 stream.c_str(), pairing.unmatched_ends(), pairing.repeated_begins());

  for (ContactLifetime& r : rows) r.dx = r.dy = r.surface_gap = r.angle_deg = NAN;
  std::string positions = "replayed at the begin steps inside the window";
  if (!o.positions) {
    positions = "not computed (--no-positions)";
  } else if (!has_tracer) {
    positions = "none: the run has no tracer";
    std::fprintf(stderr, "dragsim events: warning: %s has no tracer: no positions relative to it\n", o.dir.c_str());
  } else {
    place_rows(o.dir, rows, first, w_from, w_to, o.threads);
  }

  // The classes of contacts.json.
  std::map<std::string, std::vector<const ContactLifetime*>> classes;
  for (PairType t : {PairType::grain_grain, PairType::grain_tracer, PairType::grain_wall, PairType::tracer_wall})
    classes[pair_type_name(t)];
  std::vector<const ContactLifetime*> all, front;
  long without_position = 0;
  for (const ContactLifetime& r : rows) {
    all.push_back(&r);
    classes[pair_type_name(r.type)].push_back(&r);
    if (std::isnan(r.dx)) {
      ++without_position;
      continue;
    }
    const bool bodies = r.type == PairType::grain_grain || r.type == PairType::grain_tracer;
    if (bodies && r.surface_gap <= o.front_gap && std::fabs(r.angle_deg) <= 90.0) front.push_back(&r);
  }

  fs::path parent = out.parent_path();
  if (!parent.empty()) fs::create_directories(parent);
  const fs::path changes_out = parent / (out.stem().string() + "_changes.csv");
  if (ext == ".h5")
    write_h5(out, rows, pairing.changes(), dt);
  else
    write_csv(out, changes_out, rows, pairing.changes(), dt);

  long change_begins = 0;
  for (const ContactChangeRow& c : pairing.changes()) change_begins += c.begin ? 1 : 0;
  nlohmann::ordered_json j;
  j["source"] = o.dir;
  j["table"] = out.string();
  if (ext == ".csv") j["changes_table"] = changes_out.string();
  j["stream"] = {{"path", stream.string()},
                 {"first_step", first},
                 {"last_step", last},
                 {"tail", stream_tail_name(s.tail)},
                 {"problem", s.problem},
                 {"valid_bytes", s.valid_bytes},
                 {"file_bytes", s.file_bytes},
                 {"contact_begins", pairing.begins()},
                 {"contact_ends", pairing.ends()},
                 {"ends_without_begin", pairing.unmatched_ends()},
                 {"begins_of_open_pairs", pairing.repeated_begins()}};
  j["window"] = {{"from", w_from}, {"to", w_to}};
  j["dt"] = dt;
  j["tracer_body"] = has_tracer ? nlohmann::ordered_json(0) : nlohmann::ordered_json(nullptr);
  j["positions"] = positions;
  j["rows"] = rows.size();
  j["changes"] = {{"rows", pairing.changes().size()},
                  {"begin", change_begins},
                  {"end", static_cast<long>(pairing.changes().size()) - change_begins}};
  j["in_front"] = {
      {"definition", "grain-grain and grain-tracer contacts whose contact point at the begin step lies within "
                     "max_surface_gap of the tracer's surface and within max_angle_deg of the drive direction (-x)"},
      {"max_surface_gap", o.front_gap},
      {"max_angle_deg", 90.0},
      {"rows_without_position", without_position}};
  // Censored lifetimes are lower bounds (the contact was open before the stream began or is
  // still open at the window's end): counted, but kept out of the means, quantiles and
  // histograms, which they would pull short.
  j["note"] = "means, quantiles and histograms are over complete lifetimes only: a censored lifetime (open at the "
              "stream's first step, or still open at the window's last step) is only a lower bound on the true "
              "one, and would bias the distribution short; censored rows are counted under 'censored'";
  nlohmann::ordered_json dists;
  dists["all"] = distribution_json(lifetime_distribution(all), dt);
  for (const auto& [name, members] : classes) dists[name] = distribution_json(lifetime_distribution(members), dt);
  dists["in_front"] = distribution_json(lifetime_distribution(front), dt);
  j["lifetimes"] = dists;
  const fs::path json_out = parent / "contacts.json";
  write_file_atomically(json_out, j.dump(2) + "\n");

  const std::string written = out.string() + (ext == ".csv" ? ", " + changes_out.string() : std::string());
  std::printf("contact lifetimes of %s, steps %ld to %ld: %zu rows, %zu changes, written to %s and %s\n",
              o.dir.c_str(), w_from, w_to, rows.size(), pairing.changes().size(), written.c_str(), json_out.c_str());
  return 0;
}

}  // namespace dragsim
