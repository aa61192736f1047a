#pragma once
// Typed, self-describing parameters. Each stage's options struct lists its fields once, in a params() function, as
// Param entries (key, unit, range, documentation, accessors); JSON loading, command-line overrides, validation,
// --help text and report.json are all driven from that one list, so they cannot drift apart.
//
//   struct SmoothOptions {
//     int iterations = 5;
//     std::vector<Param> params() { return {integer("iterations", iterations, 0, 100, "", "diffusion steps")}; }
//   };
#include <functional>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

namespace psm {

enum class ParamKind { Real, Integer, Boolean, Text, Choice };

struct Param {
  std::string key;   //!< short key inside its group, e.g. "iterations"
  ParamKind kind = ParamKind::Real;
  std::string unit;  //!< "mm", "HU", "", ...
  std::string doc;
  double min = -std::numeric_limits<double>::infinity();  //!< inclusive, Real/Integer only
  double max = std::numeric_limits<double>::infinity();
  //! Real/Integer: 0 is accepted although it lies below min (a parameter where 0 means "off" or "no limit").
  bool zero_allowed = false;
  std::vector<std::string> choices;  //!< Choice only
  std::function<nlohmann::json()> get;
  std::function<void(const nlohmann::json&)> set_unchecked;  //!< value already type- and range-checked

  //! Checks type and range, then assigns. \throw psm::ConfigError naming `full_key`, the value and the allowed range.
  void set(const nlohmann::json& value, const std::string& full_key) const;
  //! Parses a command-line string ("0.5", "true", "gmm") for this parameter's kind, then set().
  void set_from_string(const std::string& text, const std::string& full_key) const;
  std::string range_text() const;  //!< "[0, 10]", "0 or [1, 10]" or "one of: a, b"
};

Param real(std::string key, double& ref, double min, double max, std::string unit, std::string doc);
Param integer(std::string key, int& ref, int min, int max, std::string unit, std::string doc);
Param flag(std::string key, bool& ref, std::string doc);
Param text(std::string key, std::string& ref, std::string doc);
//! `p` accepting 0 besides its range (Param::zero_allowed): or_zero(real("cap", cap, 1.0, 100.0, ...)).
Param or_zero(Param p);

//! An enum parameter. `names` pairs each enumerator with its spelling in config files and on the command line.
template <class E>
Param choice(std::string key, E& ref, std::vector<std::pair<E, std::string>> names, std::string doc) {
  Param p;
  p.key = std::move(key);
  p.kind = ParamKind::Choice;
  p.doc = std::move(doc);
  for (const auto& n : names) p.choices.push_back(n.second);
  p.get = [&ref, names] {
    for (const auto& n : names)
      if (n.first == ref) return nlohmann::json(n.second);
    return nlohmann::json("?");
  };
  p.set_unchecked = [&ref, names](const nlohmann::json& j) {
    const auto s = j.get<std::string>();
    for (const auto& n : names)
      if (n.second == s) ref = n.first;
  };
  return p;
}

//! A named group of parameters ("preprocess.smooth") with one line of documentation.
struct ParamGroup {
  std::string name;
  std::string doc;
  std::vector<Param> params;
};

}  // namespace psm
