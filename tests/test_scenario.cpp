// Scenario files: defaults (= scenarios/base.toml = MODEL.md), layered TOML with `extends`,
// --set overrides typed by the schema, refusal of unknown keys and impossible values,
// eta_n vs restitution, and the to_toml() round trip.
#include "checkpoint/scenario.hpp"

#include <gtest/gtest.h>
#include <stdlib.h>

#include <cmath>
#include <filesystem>
#include <optional>
#include <set>
#include <toml++/toml.h>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include "engine/restitution.hpp"

namespace dragsim {
namespace {

namespace fs = std::filesystem;

const std::string kBase = std::string(DRAGSIM_SOURCE_DIR) + "/scenarios/base.toml";
const std::string kDemo = std::string(DRAGSIM_SOURCE_DIR) + "/scenarios/demo.toml";

// A fresh directory under the system temp dir, removed with everything in it.
struct TempDir {
  fs::path path;
  TempDir() {
    std::string tmpl = (fs::temp_directory_path() / "dragsim_scenario_XXXXXX").string();
    if (!mkdtemp(tmpl.data())) throw std::runtime_error("mkdtemp failed");
    path = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  std::string write(const std::string& name, const std::string& text) const {
    const fs::path p = path / name;
    std::ofstream(p) << text;
    return p.string();
  }
};

// The value of any key, whatever its type (the Scenario API has one getter per type).
ScenarioValue value_of(const Scenario& s, const std::string& key) {
  try { return s.real(key); } catch (const std::bad_variant_access&) {}
  try { return s.integer(key); } catch (const std::bad_variant_access&) {}
  try { return s.boolean(key); } catch (const std::bad_variant_access&) {}
  return s.text(key);
}

// Every key: both set or both unset, and equal (exactly: doubles must round-trip bitwise).
void expect_same(const Scenario& a, const Scenario& b) {
  for (const std::string& key : Scenario::keys()) {
    ASSERT_EQ(a.has(key), b.has(key)) << key;
    if (a.has(key)) {
      EXPECT_EQ(value_of(a, key), value_of(b, key)) << key;
    }
  }
}

// Runs f, expects a ScenarioError, and returns its message.
template <class F>
std::string scenario_error(F&& f) {
  try {
    f();
  } catch (const ScenarioError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no ScenarioError thrown";
  return "";
}

#define EXPECT_CONTAINS(haystack, needle) \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) << "'" << (haystack) << "' lacks '" << (needle) << "'"

// Scenario() and base.toml agree on every key: base.toml is documented as "exactly the defaults".
TEST(ScenarioDefaults, DefaultConstructorEqualsBaseToml) {
  expect_same(Scenario(), Scenario::from_file(kBase));
}

// base.toml carries MODEL.md's defaults (values are written exactly in the file: compare exactly).
TEST(ScenarioDefaults, BaseTomlMatchesModelMd) {
  const Scenario s = Scenario::from_file(kBase);
  EXPECT_EQ(s.real("box.lx"), 210.0);
  EXPECT_EQ(s.real("box.ly"), 105.0);
  EXPECT_EQ(s.text("box.y_boundary"), "walls");
  EXPECT_EQ(s.real("grains.phi"), 0.76);
  EXPECT_EQ(s.real("contact.eta_n"), 0.75);
  EXPECT_FALSE(s.has("contact.restitution"));
  EXPECT_EQ(s.normal_damping(), 0.75);
  EXPECT_EQ(s.real("run.dt"), 0.002);
  EXPECT_EQ(s.real("grains.mu_s"), 0.2);
  EXPECT_EQ(s.real("tracer.force"), 0.2);
  EXPECT_EQ(s.real("tracer.diameter"), 10.0);
  EXPECT_EQ(s.real("plate.mu"), 0.0);
  EXPECT_EQ(s.real("contact.rolling_resistance"), 447.0);
}

// MODEL.md: N = 14416 at phi 0.76 in 210 x 105 (integer result: exact).
TEST(ScenarioDefaults, GrainCountMatchesModelMd) {
  EXPECT_EQ(Scenario().grain_count(), 14416);
  Scenario s;
  s.apply_override("grains.count=1000");
  EXPECT_EQ(s.grain_count(), 1000);
}

// An odd grains.count cannot be a 50:50 mixture: refused, naming the key.
TEST(ScenarioValidation, OddGrainCountRefused) {
  Scenario s;
  s.apply_override("grains.count=14415");
  EXPECT_CONTAINS(scenario_error([&] { (void)s.grain_count(); }), "grains.count");
  EXPECT_CONTAINS(scenario_error([&] { (void)s.packing_request(); }), "grains.count");
}

// demo.toml extends base.toml: the keys it sets win, every other key is base's. The keys and
// values are read from demo.toml itself (with toml++), so the test follows edits to the demo.
TEST(ScenarioLayers, DemoExtendsBase) {
  const toml::table demo = toml::parse_file(kDemo);
  ASSERT_EQ(demo["extends"].value<std::string>(), std::optional<std::string>("base.toml"));
  const Scenario s = Scenario::from_file(kDemo), base = Scenario::from_file(kBase);
  std::set<std::string> own;
  for (const auto& [section, node] : demo) {
    if (!node.is_table()) continue;
    for (const auto& [key, value] : *node.as_table()) {
      const std::string full = std::string(section.str()) + "." + std::string(key.str());
      own.insert(full);
      // base.toml's types: a TOML integer in the demo is a real for real keys.
      ScenarioValue expected;
      if (auto d = value.value_exact<double>()) {
        expected = *d;
      } else if (auto i = value.value_exact<std::int64_t>()) {
        expected = std::holds_alternative<double>(value_of(base, full)) ? ScenarioValue(static_cast<double>(*i))
                                                                        : ScenarioValue(*i);
      } else if (auto b = value.value_exact<bool>()) {
        expected = *b;
      } else {
        expected = *value.value_exact<std::string>();
      }
      EXPECT_EQ(value_of(s, full), expected) << full;
    }
  }
  EXPECT_FALSE(own.empty());
  for (const std::string& key : Scenario::keys()) {
    if (own.count(key)) continue;
    ASSERT_EQ(s.has(key), base.has(key)) << key;
    if (s.has(key)) {
      EXPECT_EQ(value_of(s, key), value_of(base, key)) << key;
    }
  }
}

// A misspelt key in a file is refused and named (not silently ignored).
TEST(ScenarioValidation, UnknownKeyInFileNamed) {
  TempDir dir;
  const std::string f = dir.write("bad.toml", "[grains]\nphii = 0.7\n");
  const std::string msg = scenario_error([&] { Scenario::from_file(f); });
  EXPECT_CONTAINS(msg, "grains.phii");
  EXPECT_CONTAINS(msg, f);
  const std::string g = dir.write("badsec.toml", "[grain]\nphi = 0.7\n");
  EXPECT_CONTAINS(scenario_error([&] { Scenario::from_file(g); }), "grain.phi");
  const std::string h = dir.write("top.toml", "steps = 10\n");
  EXPECT_CONTAINS(scenario_error([&] { Scenario::from_file(h); }), "steps");
}

// A misspelt key in --set is refused and named.
TEST(ScenarioValidation, UnknownKeyViaSetNamed) {
  Scenario s;
  EXPECT_CONTAINS(scenario_error([&] { s.apply_override("grains.phii=0.7"); }), "grains.phii");
  EXPECT_CONTAINS(scenario_error([&] { s.apply_override("nosuch.key=1"); }), "nosuch.key");
  EXPECT_CONTAINS(scenario_error([&] { s.apply_override("grains.phi"); }), "grains.phi");  // no '='
}

// Impossible values are refused via --set, each message naming the key.
TEST(ScenarioValidation, ImpossibleValuesViaSetNamed) {
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"grains.phi", "0"},          {"grains.phi", "-0.1"},     {"grains.phi", "0.9"},
      {"grains.phi", "0.95"},       {"run.dt", "0"},            {"run.dt", "-0.001"},
      {"contact.normal_stiffness", "-1"}, {"contact.normal_stiffness", "0"},
      {"contact.eta_n", "-0.1"},    {"box.y_boundary", "sideways"}, {"run.dt", "fast"},
      {"grains.phi", "abc"},        {"grains.phi", "nan"},      {"run.dt", "inf"},
      {"run.steps", "1.5"},         {"run.steps", "-1"},        {"contact.clip_normal", "yes"},
      {"contact.restitution", "0"}, {"contact.restitution", "1.1"}, {"box.lx", ""},
  };
  for (const auto& [key, value] : bad) {
    Scenario s;
    const std::string msg = scenario_error([&] { s.apply_override(key + "=" + value); });
    EXPECT_CONTAINS(msg, key) << " for " << key << "=" << value;
  }
}

// The same impossible values in a TOML file are refused naming the key (the file path too for types).
TEST(ScenarioValidation, ImpossibleValuesInFileNamed) {
  TempDir dir;
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"grains.phi", "[grains]\nphi = 0.0\n"},
      {"grains.phi", "[grains]\nphi = 0.9\n"},
      {"run.dt", "[run]\ndt = 0.0\n"},
      {"run.dt", "[run]\ndt = -1.0\n"},
      {"contact.normal_stiffness", "[contact]\nnormal_stiffness = -1.0\n"},
      {"contact.eta_n", "[contact]\neta_n = -0.5\n"},
      {"box.y_boundary", "[box]\ny_boundary = \"sideways\"\n"},
      {"run.dt", "[run]\ndt = \"0.002\"\n"},
      {"run.steps", "[run]\nsteps = 2.5\n"},
      {"contact.clip_normal", "[contact]\nclip_normal = 1\n"},
  };
  int n = 0;
  for (const auto& [key, text] : bad) {
    const std::string f = dir.write("bad" + std::to_string(n++) + ".toml", text);
    EXPECT_CONTAINS(scenario_error([&] { Scenario::from_file(f); }), key) << " in\n" << text;
  }
  const std::string typed = dir.write("typed.toml", "[run]\ndt = \"fast\"\n");
  EXPECT_CONTAINS(scenario_error([&] { Scenario::from_file(typed); }), typed);
}

// Integer TOML values are accepted for real keys, and integral floats for integer keys.
TEST(ScenarioLayers, NumericTypePromotionInFile) {
  TempDir dir;
  const std::string f = dir.write("ok.toml", "[box]\nlx = 30\n[run]\nsteps = 1e5\n");
  const Scenario s = Scenario::from_file(f);
  EXPECT_EQ(s.real("box.lx"), 30.0);
  EXPECT_EQ(s.integer("run.steps"), 100000);
}

// eta_n and restitution say the same thing: both in one file is ambiguous and refused.
TEST(ScenarioDamping, EtaAndRestitutionInOneFileRefused) {
  TempDir dir;
  const std::string f = dir.write("both.toml", "[contact]\neta_n = 0.5\nrestitution = 0.9\n");
  const std::string msg = scenario_error([&] { Scenario::from_file(f); });
  EXPECT_CONTAINS(msg, "eta_n");
  EXPECT_CONTAINS(msg, "restitution");
}

// restitution 0.92 -> eta_n 0.0375 (MODEL.md table, 3 significant figures: 1e-4), and it
// inverts the closed form e(eta) for the small-small pair (m_eff 0.5) to rounding (1e-12).
TEST(ScenarioDamping, RestitutionGivesModelMdEta) {
  TempDir dir;
  const std::string f = dir.write("e.toml", "extends = \"" + kBase + "\"\n[contact]\nrestitution = 0.92\n");
  const Scenario s = Scenario::from_file(f);
  EXPECT_TRUE(s.has("contact.restitution"));
  EXPECT_FALSE(s.has("contact.eta_n"));
  EXPECT_NEAR(s.normal_damping(), 0.0375, 1e-4);
  EXPECT_NEAR(s.model().normal_damping, 0.0375, 1e-4);
  EXPECT_NEAR(restitution_coefficient(1.0, s.normal_damping(), 0.5), 0.92, 1e-12);
  // Tangential damping follows the derived eta_n through its ratio (exact product).
  EXPECT_EQ(s.model().tangential_damping, s.real("contact.tangential_damping_ratio") * s.normal_damping());
}

// A later layer may switch from eta_n to restitution and back: the later one wins.
TEST(ScenarioDamping, LaterLayerSwitchesEtaAndRestitution) {
  Scenario s = Scenario::from_file(kBase);  // eta_n = 0.75
  s.apply_override("contact.restitution=0.92");
  EXPECT_FALSE(s.has("contact.eta_n"));
  EXPECT_NEAR(s.normal_damping(), 0.0375, 1e-4);  // MODEL.md table value, 3 significant figures
  s.apply_override("contact.eta_n=0.5");
  EXPECT_FALSE(s.has("contact.restitution"));
  EXPECT_EQ(s.normal_damping(), 0.5);
  // A file layer that extends one with restitution may go back to eta_n as well.
  TempDir dir;
  dir.write("e.toml", "extends = \"" + kBase + "\"\n[contact]\nrestitution = 0.92\n");
  const std::string g = dir.write("eta.toml", "extends = \"e.toml\"\n[contact]\neta_n = 0.3\n");
  const Scenario t = Scenario::from_file(g);
  EXPECT_FALSE(t.has("contact.restitution"));
  EXPECT_EQ(t.normal_damping(), 0.3);
}

// --set values are typed by the schema: bare strings, 1e5 as an integer, non-numbers refused.
TEST(ScenarioOverride, TypedBySchema) {
  Scenario s;
  s.apply_override("box.y_boundary=periodic");
  EXPECT_EQ(s.text("box.y_boundary"), "periodic");
  s.apply_override("box.y_boundary=\"walls\"");  // quoted also accepted
  EXPECT_EQ(s.text("box.y_boundary"), "walls");
  s.apply_override("run.steps=1e5");
  EXPECT_EQ(s.integer("run.steps"), 100000);
  s.apply_override("box.lx=30");  // an integer literal for a real key
  EXPECT_EQ(s.real("box.lx"), 30.0);
  s.apply_override("contact.clip_normal=true");
  EXPECT_TRUE(s.boolean("contact.clip_normal"));
  s.apply_override("run.seed=9000000000000000001");  // exact beyond double precision
  EXPECT_EQ(s.integer("run.seed"), 9000000000000000001LL);
  EXPECT_CONTAINS(scenario_error([&] { s.apply_override("grains.phi=abc"); }), "grains.phi");
  EXPECT_EQ(s.real("grains.phi"), 0.76);  // a refused override changes nothing
}

// to_toml() re-reads to the same value for every key (doubles bitwise), with eta_n set.
TEST(ScenarioRoundTrip, ModifiedScenarioRereadsIdentically) {
  Scenario s;
  for (const char* o : {"box.lx=30", "box.ly=20.5", "box.y_boundary=periodic", "grains.phi=0.30000000000000004",
                        "grains.count=1234", "tracer.mass=1e-7", "tracer.drive=velocity", "tracer.velocity=0.1",
                        "tracer.rotation=fixed", "contact.eta_n=0.123456789012345678", "contact.clip_normal=true",
                        "contact.rolling_resistance=0.894", "plate.mu=0.05", "run.dt=0.001", "run.steps=123",
                        "run.seed=9000000000000000001", "packing.max_overlap=1e-9", "output.sample_every=7",
                        "walls.mu_s=0", "tracer.force=123456789.125"})
    s.apply_override(o);
  TempDir dir;
  const std::string f = dir.write("resolved.toml", s.to_toml());
  const Scenario back = Scenario::from_file(f);
  expect_same(s, back);
  EXPECT_EQ(back.to_toml(), s.to_toml());
}

// The round trip keeps restitution (and not eta_n) when restitution was the one set.
TEST(ScenarioRoundTrip, RestitutionSurvives) {
  Scenario s;
  s.apply_override("contact.restitution=0.92");
  TempDir dir;
  const std::string f = dir.write("resolved.toml", s.to_toml());
  const Scenario back = Scenario::from_file(f);
  expect_same(s, back);
  EXPECT_TRUE(back.has("contact.restitution"));
  EXPECT_FALSE(back.has("contact.eta_n"));
  EXPECT_EQ(back.normal_damping(), s.normal_damping());
}

// The defaults' to_toml() re-reads to the defaults (and so to base.toml).
TEST(ScenarioRoundTrip, DefaultsRereadIdentically) {
  TempDir dir;
  const std::string f = dir.write("resolved.toml", Scenario().to_toml());
  expect_same(Scenario(), Scenario::from_file(f));
}

// A TOML syntax error names the file and its line (here line 3).
TEST(ScenarioFiles, SyntaxErrorNamesFileAndLine) {
  TempDir dir;
  const std::string f = dir.write("syntax.toml", "[box]\nlx = 30.0\nly = = 20\n");
  const std::string msg = scenario_error([&] { Scenario::from_file(f); });
  EXPECT_CONTAINS(msg, f + ":3");
}

// `extends` naming a missing file says which file is missing, and from which file.
TEST(ScenarioFiles, MissingExtendsIsClear) {
  TempDir dir;
  const std::string f = dir.write("child.toml", "extends = \"no_such_parent.toml\"\n[box]\nlx = 30.0\n");
  const std::string msg = scenario_error([&] { Scenario::from_file(f); });
  EXPECT_CONTAINS(msg, "no_such_parent.toml");
  EXPECT_CONTAINS(msg, "does not exist");
  EXPECT_CONTAINS(msg, f);
}

// A missing scenario file is a ScenarioError naming the path.
TEST(ScenarioFiles, MissingFileIsClear) {
  EXPECT_CONTAINS(scenario_error([] { Scenario::from_file("/nonexistent/dragsim.toml"); }), "/nonexistent/dragsim.toml");
}

// An `extends` cycle is refused with an error (it used to recurse until the stack overflowed).
TEST(ScenarioFiles, ExtendsCycleRefused) {
  TempDir dir;
  const std::string self = dir.write("self.toml", "extends = \"self.toml\"\n");
  EXPECT_CONTAINS(scenario_error([&] { Scenario::from_file(self); }), "cycle");
  dir.write("a.toml", "extends = \"b.toml\"\n");
  const std::string b = dir.write("b.toml", "extends = \"a.toml\"\n");
  EXPECT_CONTAINS(scenario_error([&] { Scenario::from_file(b); }), "cycle");
  // A chain of three distinct layers is no cycle.
  dir.write("p.toml", "extends = \"" + kBase + "\"\n[box]\nlx = 50.0\n");
  dir.write("q.toml", "extends = \"p.toml\"\n");
  const std::string r = dir.write("r.toml", "extends = \"q.toml\"\n[box]\nly = 30.0\n");
  const Scenario s = Scenario::from_file(r);
  EXPECT_EQ(s.real("box.lx"), 50.0);
  EXPECT_EQ(s.real("box.ly"), 30.0);
}

// Cross-key checks in model(): a tracer that does not fit the box is refused naming the key.
TEST(ScenarioValidation, TracerTooLargeForBox) {
  Scenario s;
  s.apply_override("box.ly=10");
  s.apply_override("tracer.diameter=6");
  EXPECT_CONTAINS(scenario_error([&] { (void)s.model(); }), "tracer.diameter");
}

}  // namespace
}  // namespace dragsim
