// Scenario files: a fixed schema of every MODEL.md parameter with its default, TOML files
// (optionally `extends = "base.toml"`), and `--set section.key=value` overrides typed by
// the schema. Unknown keys and impossible values are refused with a message naming the key.
#pragma once
#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

#include <toml++/toml.h>

#include "engine/model.hpp"
#include "engine/packing.hpp"

namespace dragsim {

struct ScenarioError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

using ScenarioValue = std::variant<double, std::int64_t, bool, std::string>;

class Scenario {
 public:
  Scenario();  // every key at its default: exactly scenarios/base.toml
  static Scenario from_file(const std::string& path);

  void apply_file(const std::string& path);                  // one layer; may `extends`
  void apply_text(const std::string& toml, const std::string& origin);  // a stored scenario
  void apply_override(const std::string& assignment);        // "section.key=value"
  void apply_overrides(const std::vector<std::string>& assignments);  // one --set layer
  void set(const std::string& key, const ScenarioValue& v);  // "section.key", typed

  double real(const std::string& key) const;
  std::int64_t integer(const std::string& key) const;
  bool boolean(const std::string& key) const;
  const std::string& text(const std::string& key) const;
  bool has(const std::string& key) const { return values_.count(key) != 0; }
  std::string value_text(const std::string& key) const;  // as written in TOML; "" when unset

  // The resolved scenario as TOML, every key spelled out, re-loadable.
  std::string to_toml() const;

  // Derived settings.
  Model model() const;
  double normal_damping() const;  // eta_n, from `eta_n` or from `restitution`
  int grain_count() const;        // N = 2 round(phi lx ly / (2 a_bar)), or grains.count
  PackingRequest packing_request() const;

  static std::vector<std::string> keys();

 private:
  void validate(const std::string& key, const ScenarioValue& v) const;
  void apply_table(const toml::table& table, const std::string& origin);
  void apply_layer(const std::map<std::string, ScenarioValue>& layer, const std::string& origin);
  std::map<std::string, ScenarioValue> values_;
};

}  // namespace dragsim
