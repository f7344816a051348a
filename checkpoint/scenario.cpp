// The scenario schema and its TOML reader. The schema table below is the single list of
// keys: defaults, types, bounds and a one-line meaning each (written into resolved files).
#include "checkpoint/scenario.hpp"

#include <charconv>
#include <cmath>
#include <filesystem>
#include <sstream>
#include <toml++/toml.h>

#include "engine/restitution.hpp"

namespace dragsim {
namespace {

enum class Kind { real, integer, boolean, text };

struct KeySpec {
  const char* key;
  Kind kind;
  ScenarioValue fallback;  // the MODEL.md default
  double low, high;        // numeric bounds (inclusive unless noted by open_low/open_high)
  bool open_low, open_high;
  std::vector<std::string> choices;  // for text keys
  bool optional;           // no default: unset unless given (only contact.restitution)
  const char* meaning;
};

constexpr double inf = INFINITY;

const std::vector<KeySpec>& schema() {
  static const std::vector<KeySpec> specs = {
      {"box.lx", Kind::real, 210.0, 0, inf, true, false, {}, false, "box length along x (periodic), d"},
      {"box.ly", Kind::real, 105.0, 0, inf, true, false, {}, false, "box height along y, d"},
      {"box.y_boundary", Kind::text, std::string("walls"), 0, 0, false, false, {"walls", "periodic"}, false,
       "flat immovable walls at y = 0 and y = ly, or periodic y"},
      {"walls.mu_s", Kind::real, 0.2, 0, inf, false, false, {}, false, "Coulomb coefficient at the walls"},
      {"grains.phi", Kind::real, 0.76, 0, 0.9, true, true, {}, false,
       "area fraction of the grains over lx ly (tracer not counted)"},
      {"grains.count", Kind::integer, std::int64_t{0}, 0, 1e9, false, false, {}, false,
       "number of grains (even); 0 = from phi, N = 2 round(phi lx ly / (2 a_bar))"},
      {"grains.mu_s", Kind::real, 0.2, 0, inf, false, false, {}, false,
       "Coulomb coefficient between bodies; 0 = frictionless grains"},
      {"grains.small_diameter", Kind::real, 1.0, 0, inf, true, false, {}, false, "diameter of small grains, d"},
      {"grains.large_diameter", Kind::real, 1.4, 0, inf, true, false, {}, false, "diameter of large grains, d"},
      {"tracer.diameter", Kind::real, 10.0, 0, inf, false, false, {}, false, "tracer diameter D; 0 = no tracer"},
      {"tracer.mass", Kind::real, 0.0, 0, inf, false, false, {}, false,
       "tracer mass; 0 = same areal density as the grains, (D/d)^2"},
      {"tracer.drive", Kind::text, std::string("force"), 0, 0, false, false, {"force", "velocity"}, false,
       "pull with constant force F_ex, or move at constant velocity"},
      {"tracer.force", Kind::real, 0.2, 0, inf, false, false, {}, false, "F_ex, along -x, k_n d"},
      {"tracer.velocity", Kind::real, 0.0, 0, inf, false, false, {}, false,
       "tracer speed along -x for drive = velocity, d / tau"},
      {"tracer.rotation", Kind::text, std::string("damped"), 0, 0, false, false, {"damped", "free", "fixed"}, false,
       "tracer spin: rolling resistance like the grains, free, or fixed at 0"},
      {"contact.normal_stiffness", Kind::real, 1.0, 0, inf, true, false, {}, false, "k_n (the force unit)"},
      {"contact.eta_n", Kind::real, 0.75, 0, inf, false, false, {}, false,
       "normal dashpot, sqrt(m k_n); the paper's literal 0.75"},
      {"contact.restitution", Kind::real, 0.92, 0, 1, true, false, {}, true,
       "instead of eta_n: small-small restitution from which eta_n is derived"},
      {"contact.tangential_stiffness_ratio", Kind::real, 2.0 / 7.0, 0, inf, true, false, {}, false, "k_t / k_n"},
      {"contact.tangential_damping_ratio", Kind::real, 2.0 / 7.0, 0, inf, false, false, {}, false, "eta_t / eta_n"},
      {"contact.rolling_resistance", Kind::real, 447.0, 0, inf, false, false, {}, false,
       "zeta_w, torque per angular velocity (MODEL.md: 447 literal, 0.894 consistent)"},
      {"contact.clip_normal", Kind::boolean, false, 0, 0, false, false, {}, false,
       "clip the normal force at zero (no dashpot pull); false = the paper"},
      {"plate.mu", Kind::real, 0.0, 0, inf, false, false, {}, false, "bottom-plate Coulomb friction mu"},
      {"plate.g", Kind::real, 0.002, 0, inf, true, false, {}, false, "gravity, k_n = 500 m g / d"},
      {"run.dt", Kind::real, 0.002, 0, inf, true, false, {}, false, "time step, tau"},
      {"run.steps", Kind::integer, std::int64_t{100000}, 0, 1e15, false, false, {}, false, "steps to run (0: just make the start state and its checkpoint)"},
      {"run.seed", Kind::integer, std::int64_t{1}, 0, 9.2e18, false, false, {}, false, "packing seed"},
      {"run.skin", Kind::real, 0.05, 0, inf, true, false, {}, false,
       "Verlet skin, d; with adaptive_skin the smallest and the first (speed only, never results)"},
      {"run.adaptive_skin", Kind::boolean, true, 0, 0, false, false, {}, false,
       "re-choose the skin at each list rebuild from the grains' drift, up to 5 x skin (speed only)"},
      {"run.threads", Kind::integer, std::int64_t{1}, 1, 1024, false, false, {}, false,
       "threads (results never depend on it)"},
      {"packing.max_overlap", Kind::real, 1e-6, 0, inf, true, false, {}, false, "largest overlap accepted, d"},
      {"packing.max_iterations", Kind::integer, std::int64_t{3000000}, 1, 1e12, false, false, {}, false,
       "FIRE iteration budget"},
      {"output.sample_every", Kind::integer, std::int64_t{10}, 1, 1e12, false, false, {}, false,
       "steps between tracer samples (tracer.csv, means)"},
      {"output.checkpoint_every", Kind::integer, std::int64_t{10000}, 1, 1e15, false, false, {}, false,
       "steps between checkpoints (also one at the start and at the end)"},
      {"output.keep_checkpoints", Kind::integer, std::int64_t{0}, 0, 1e9, false, false, {}, false,
       "checkpoints kept, newest first; 0 = all (audit needs them all); at least 2 otherwise"},
      {"output.events", Kind::boolean, true, 0, 0, false, false, {}, false,
       "write the contact-event stream (events/)"},
      {"output.digest_every", Kind::integer, std::int64_t{1000}, 1, 1e15, false, false, {}, false,
       "steps between state digests in the event stream"},
      {"output.force_chain_every", Kind::integer, std::int64_t{0}, 0, 1e15, false, false, {}, false,
       "steps between force-chain frames in the event stream; 0 = none"},
  };
  return specs;
}

const KeySpec* find_spec(const std::string& key) {
  for (const KeySpec& s : schema())
    if (key == s.key) return &s;
  return nullptr;
}

std::string known_keys_hint(const std::string& key) {
  const std::string section = key.substr(0, key.find('.'));
  std::string list;
  for (const KeySpec& s : schema())
    if (std::string(s.key).rfind(section + ".", 0) == 0) list += (list.empty() ? "" : ", ") + std::string(s.key);
  if (list.empty()) {
    for (const KeySpec& s : schema()) {
      const std::string sec = std::string(s.key).substr(0, std::string(s.key).find('.'));
      if (list.find(sec) == std::string::npos) list += (list.empty() ? "" : ", ") + sec;
    }
    return " (known sections: " + list + ")";
  }
  return " (known keys: " + list + ")";
}

std::string format_real(double v) {
  char buf[64];
  auto res = std::to_chars(buf, buf + sizeof buf, v);
  std::string s(buf, res.ptr);
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

std::string format_value(const ScenarioValue& v) {
  if (auto d = std::get_if<double>(&v)) return format_real(*d);
  if (auto i = std::get_if<std::int64_t>(&v)) return std::to_string(*i);
  if (auto b = std::get_if<bool>(&v)) return *b ? "true" : "false";
  return "\"" + std::get<std::string>(v) + "\"";
}

ScenarioValue from_node(const toml::node& node, const KeySpec& spec, const std::string& where) {
  switch (spec.kind) {
    case Kind::real:
      if (auto v = node.value_exact<double>()) return *v;
      if (auto v = node.value_exact<std::int64_t>()) return static_cast<double>(*v);
      break;
    case Kind::integer:
      if (auto v = node.value_exact<std::int64_t>()) return *v;
      if (auto v = node.value_exact<double>())
        if (std::floor(*v) == *v && std::fabs(*v) < 9e15) return static_cast<std::int64_t>(*v);
      break;
    case Kind::boolean:
      if (auto v = node.value_exact<bool>()) return *v;
      break;
    case Kind::text:
      if (auto v = node.value_exact<std::string>()) return *v;
      break;
  }
  static const char* names[] = {"a number", "an integer", "true or false", "a string"};
  throw ScenarioError(where + ": " + spec.key + " must be " + names[static_cast<int>(spec.kind)]);
}

ScenarioValue from_text(const std::string& text, const KeySpec& spec) {
  const std::string what = std::string("--set ") + spec.key + "=" + text;
  switch (spec.kind) {
    case Kind::real: {
      double v = 0;
      auto res = std::from_chars(text.data(), text.data() + text.size(), v);
      if (res.ec != std::errc() || res.ptr != text.data() + text.size() || text.empty())
        throw ScenarioError(what + ": " + spec.key + " must be a number");
      return v;
    }
    case Kind::integer: {
      std::int64_t v = 0;
      auto res = std::from_chars(text.data(), text.data() + text.size(), v);
      if (res.ec == std::errc() && res.ptr == text.data() + text.size() && !text.empty()) return v;
      double d = 0;  // accept 1e5 and 100000.0
      auto res2 = std::from_chars(text.data(), text.data() + text.size(), d);
      if (res2.ec == std::errc() && res2.ptr == text.data() + text.size() && std::floor(d) == d &&
          std::fabs(d) < 9e15)
        return static_cast<std::int64_t>(d);
      throw ScenarioError(what + ": " + spec.key + " must be an integer");
    }
    case Kind::boolean:
      if (text == "true") return true;
      if (text == "false") return false;
      throw ScenarioError(what + ": " + spec.key + " must be true or false");
    case Kind::text: {
      std::string s = text;
      if (s.size() >= 2 && (s.front() == '"' || s.front() == '\'') && s.back() == s.front())
        s = s.substr(1, s.size() - 2);
      return s;
    }
  }
  return text;
}

}  // namespace

Scenario::Scenario() {
  for (const KeySpec& s : schema())
    if (!s.optional) values_[s.key] = s.fallback;
}

std::vector<std::string> Scenario::keys() {
  std::vector<std::string> k;
  for (const KeySpec& s : schema()) k.push_back(s.key);
  return k;
}

void Scenario::validate(const std::string& key, const ScenarioValue& v) const {
  const KeySpec* spec = find_spec(key);
  if (!spec) throw ScenarioError("unknown scenario key '" + key + "'" + known_keys_hint(key));
  if (spec->kind == Kind::text) {
    const std::string& s = std::get<std::string>(v);
    for (const std::string& c : spec->choices)
      if (s == c) return;
    std::string list;
    for (const std::string& c : spec->choices) list += (list.empty() ? "\"" : ", \"") + c + "\"";
    throw ScenarioError(key + " = \"" + s + "\" is not one of " + list);
  }
  if (spec->kind == Kind::boolean) return;
  if (key == "output.keep_checkpoints" && std::get<std::int64_t>(v) == 1)
    throw ScenarioError("output.keep_checkpoints = 1 would delete the previous checkpoint before the new one is "
                        "safe; use 0 (keep all) or at least 2");
  const double x = spec->kind == Kind::real ? std::get<double>(v) : static_cast<double>(std::get<std::int64_t>(v));
  const bool low_ok = spec->open_low ? x > spec->low : x >= spec->low;
  const bool high_ok = spec->open_high ? x < spec->high : x <= spec->high;
  if (!std::isfinite(x) || !low_ok || !high_ok) {
    std::ostringstream msg;
    msg << key << " = " << format_value(v) << " is impossible: it must be "
        << (spec->open_low ? "> " : ">= ") << format_real(spec->low);
    if (std::isfinite(spec->high)) msg << " and " << (spec->open_high ? "< " : "<= ") << format_real(spec->high);
    msg << " (" << spec->meaning << ")";
    throw ScenarioError(msg.str());
  }
}

void Scenario::set(const std::string& key, const ScenarioValue& v) {
  validate(key, v);
  // eta_n and restitution are two ways to say one thing: the later layer wins.
  if (key == "contact.restitution") values_.erase("contact.eta_n");
  if (key == "contact.eta_n") values_.erase("contact.restitution");
  values_[key] = v;
}

void Scenario::apply_layer(const std::map<std::string, ScenarioValue>& layer, const std::string& origin) {
  if (layer.count("contact.eta_n") && layer.count("contact.restitution"))
    throw ScenarioError(origin + ": set contact.eta_n or contact.restitution, not both");
  for (const auto& [key, value] : layer) set(key, value);
}

void Scenario::apply_overrides(const std::vector<std::string>& assignments) {
  // One command line is one layer: eta_n and restitution together are refused, as in a file.
  std::map<std::string, ScenarioValue> layer;
  for (const std::string& a : assignments) {
    const auto eq = a.find('=');
    if (eq == std::string::npos || eq == 0) throw ScenarioError("--set '" + a + "': expected section.key=value");
    const std::string key = a.substr(0, eq);
    const KeySpec* spec = find_spec(key);
    if (!spec) throw ScenarioError("--set: unknown scenario key '" + key + "'" + known_keys_hint(key));
    layer[key] = from_text(a.substr(eq + 1), *spec);
  }
  apply_layer(layer, "--set");
}

void Scenario::apply_override(const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw ScenarioError("--set '" + assignment + "': expected section.key=value");
  const std::string key = assignment.substr(0, eq);
  const KeySpec* spec = find_spec(key);
  if (!spec) throw ScenarioError("--set: unknown scenario key '" + key + "'" + known_keys_hint(key));
  set(key, from_text(assignment.substr(eq + 1), *spec));
}

void Scenario::apply_file(const std::string& path) {
  // Files being read, outermost first: an `extends` cycle is refused instead of recursing forever.
  static thread_local std::vector<std::filesystem::path> chain;
  std::error_code canon_ec;
  const std::filesystem::path canonical = std::filesystem::weakly_canonical(path, canon_ec);
  for (const auto& p : chain)
    if (p == canonical) throw ScenarioError(path + ": extends forms a cycle (the file extends itself)");
  chain.push_back(canonical);
  struct Pop {
    ~Pop() { chain.pop_back(); }
  } pop;
  toml::table table;
  try {
    table = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    std::ostringstream msg;
    msg << path << ":" << e.source().begin.line << ":" << e.source().begin.column << ": " << e.description();
    throw ScenarioError(msg.str());
  } catch (const std::exception& e) {
    throw ScenarioError(path + ": " + e.what());
  }
  if (auto parent = table["extends"]) {
    auto name = parent.value<std::string>();
    if (!name) throw ScenarioError(path + ": extends must be a file name string");
    const auto parent_path = (std::filesystem::path(path).parent_path() / *name).string();
    if (!std::filesystem::exists(parent_path))
      throw ScenarioError(path + ": extends \"" + *name + "\", but " + parent_path + " does not exist");
    apply_file(parent_path);
  }
  apply_table(table, path);
}

void Scenario::apply_text(const std::string& text, const std::string& origin) {
  toml::table table;
  try {
    table = toml::parse(text, origin);
  } catch (const toml::parse_error& e) {
    std::ostringstream msg;
    msg << origin << ":" << e.source().begin.line << ":" << e.source().begin.column << ": " << e.description();
    throw ScenarioError(msg.str());
  }
  if (table.contains("extends")) throw ScenarioError(origin + ": a stored scenario cannot use extends");
  apply_table(table, origin);
}

void Scenario::apply_table(const toml::table& table, const std::string& path) {
  std::map<std::string, ScenarioValue> layer;
  for (const auto& [section_key, section_node] : table) {
    const std::string section(section_key.str());
    if (section == "extends") continue;
    const toml::table* section_table = section_node.as_table();
    if (!section_table)
      throw ScenarioError(path + ": unknown top-level key '" + section + "'" + known_keys_hint(section + "."));
    for (const auto& [key, node] : *section_table) {
      const std::string full = section + "." + std::string(key.str());
      const KeySpec* spec = find_spec(full);
      if (!spec) throw ScenarioError(path + ": unknown scenario key '" + full + "'" + known_keys_hint(full));
      layer[full] = from_node(node, *spec, path);
    }
  }
  apply_layer(layer, path);
}

Scenario Scenario::from_file(const std::string& path) {
  if (!std::filesystem::exists(path)) throw ScenarioError("scenario file " + path + " does not exist");
  Scenario s;
  s.apply_file(path);
  return s;
}

double Scenario::real(const std::string& key) const { return std::get<double>(values_.at(key)); }
std::int64_t Scenario::integer(const std::string& key) const { return std::get<std::int64_t>(values_.at(key)); }
bool Scenario::boolean(const std::string& key) const { return std::get<bool>(values_.at(key)); }
const std::string& Scenario::text(const std::string& key) const { return std::get<std::string>(values_.at(key)); }

std::string Scenario::value_text(const std::string& key) const {
  auto it = values_.find(key);
  return it == values_.end() ? std::string() : format_value(it->second);
}

std::string Scenario::to_toml() const {
  std::ostringstream out;
  out << "# Resolved dragsim scenario: every key, defaults spelled out (MODEL.md units).\n";
  std::string section;
  for (const KeySpec& s : schema()) {
    const std::string key = s.key;
    const std::string sec = key.substr(0, key.find('.'));
    if (sec != section) {
      out << (section.empty() ? "" : "\n") << "[" << sec << "]\n";
      section = sec;
    }
    const std::string name = key.substr(key.find('.') + 1);
    auto it = values_.find(key);
    if (it == values_.end()) {
      if (key == "contact.eta_n")
        out << "# eta_n = " << format_real(normal_damping()) << "  (derived from restitution)\n";
      else
        out << "# " << name << " = " << format_value(s.fallback) << "  # unset; " << s.meaning << "\n";
      continue;
    }
    out << name << " = " << format_value(it->second) << "  # " << s.meaning << "\n";
  }
  return out.str();
}

double Scenario::normal_damping() const {
  if (has("contact.restitution")) {
    const double e = real("contact.restitution");
    if (e >= 1.0) return 0.0;
    const double ds = real("grains.small_diameter");
    const double m = ds * ds;  // small-grain mass (areal density 1 per d^2)
    return damping_for_restitution(real("contact.normal_stiffness"), e, reduced_mass(m, m));
  }
  return real("contact.eta_n");
}

int Scenario::grain_count() const {
  const std::int64_t count = integer("grains.count");
  if (count > 0) {
    if (count % 2) throw ScenarioError("grains.count = " + std::to_string(count) + " must be even (50:50 mixture)");
    return static_cast<int>(count);
  }
  const double ds = real("grains.small_diameter"), dl = real("grains.large_diameter");
  const double mean_area = M_PI / 4.0 * (ds * ds + dl * dl) / 2.0;
  return 2 * static_cast<int>(std::lround(real("grains.phi") * real("box.lx") * real("box.ly") / (2.0 * mean_area)));
}

Model Scenario::model() const {
  Model m;
  m.box_x = real("box.lx");
  m.box_y = real("box.ly");
  m.y_boundary = text("box.y_boundary") == "walls" ? YBoundary::walls : YBoundary::periodic;
  m.normal_stiffness = real("contact.normal_stiffness");
  m.normal_damping = normal_damping();
  m.tangential_stiffness = real("contact.tangential_stiffness_ratio") * m.normal_stiffness;
  m.tangential_damping = real("contact.tangential_damping_ratio") * m.normal_damping;
  m.grain_friction = real("grains.mu_s");
  m.wall_friction = real("walls.mu_s");
  m.clip_normal_force = boolean("contact.clip_normal");
  m.rolling_resistance = real("contact.rolling_resistance");
  m.plate_friction = real("plate.mu");
  m.gravity = real("plate.g");
  const std::string& drive = text("tracer.drive");
  m.tracer_drive = drive == "force" ? TracerDrive::force : TracerDrive::velocity;
  m.tracer_force = real("tracer.force");
  m.tracer_velocity = real("tracer.velocity");
  const std::string& rot = text("tracer.rotation");
  m.tracer_rotation = rot == "damped" ? TracerRotation::damped
                      : rot == "free" ? TracerRotation::free
                                      : TracerRotation::fixed;
  m.dt = real("run.dt");
  m.skin = real("run.skin");
  m.adaptive_skin = boolean("run.adaptive_skin");
  const double tracer_d = real("tracer.diameter");
  if (tracer_d >= std::min(m.box_x, m.box_y) / 2.0)
    throw ScenarioError("tracer.diameter = " + format_real(tracer_d) + " does not fit: it must be below half of "
                        "min(box.lx, box.ly)");
  if (real("grains.large_diameter") < real("grains.small_diameter"))
    throw ScenarioError("grains.large_diameter must be at least grains.small_diameter");
  return m;
}

PackingRequest Scenario::packing_request() const {
  PackingRequest r;
  r.box_x = real("box.lx");
  r.box_y = real("box.ly");
  r.walls_y = text("box.y_boundary") == "walls";
  r.tracer_diameter = real("tracer.diameter");
  r.grain_count = grain_count();
  r.small_diameter = real("grains.small_diameter");
  r.large_diameter = real("grains.large_diameter");
  r.max_overlap = real("packing.max_overlap");
  r.max_iterations = integer("packing.max_iterations");
  r.seed = static_cast<std::uint64_t>(integer("run.seed"));
  return r;
}

}  // namespace dragsim
