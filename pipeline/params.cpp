#include "pipeline/params.h"

#include <cmath>
#include <sstream>

#include "pipeline/errors.h"
#include "pipeline/text.h"

namespace psm {
namespace {

std::string number_text(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

std::string Param::range_text() const {
  switch (kind) {
    case ParamKind::Real:
    case ParamKind::Integer:
      return (zero_allowed && min > 0.0 ? "0 or [" : "[") + number_text(min) + ", " + number_text(max) + "]";
    case ParamKind::Boolean: return "true or false";
    case ParamKind::Text: return "any text";
    case ParamKind::Choice: {
      std::string s = "one of:";
      for (std::size_t i = 0; i < choices.size(); ++i) s += (i ? ", " : " ") + choices[i];
      return s;
    }
  }
  return "";
}

void Param::set(const nlohmann::json& value, const std::string& full_key) const {
  auto fail = [&](const std::string& why) {
    // error_handler_t::replace: a command-line string need not be valid UTF-8, and dump() would throw type_error.316
    throw ConfigError("parameter '" + full_key + "' = " +
                      value.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + ": " + why +
                      " (allowed: " + range_text() +
                      (unit.empty() ? "" : ", unit " + unit) + ")");
  };
  switch (kind) {
    case ParamKind::Real:
    case ParamKind::Integer: {
      if (!value.is_number()) fail("not a number");
      const double v = value.get<double>();
      if (!std::isfinite(v)) fail("not finite");
      if (kind == ParamKind::Integer && !value.is_number_integer() && std::floor(v) != v) fail("not a whole number");
      if ((v < min || v > max) && !(zero_allowed && v == 0.0)) fail("out of range");
      break;
    }
    case ParamKind::Boolean:
      if (!value.is_boolean()) fail("not true or false");
      break;
    case ParamKind::Text:
      if (!value.is_string()) fail("not a string");
      break;
    case ParamKind::Choice: {
      if (!value.is_string()) fail("not a string");
      bool known = false;
      for (const auto& c : choices) known = known || c == value.get<std::string>();
      if (!known) fail("unknown choice");
      break;
    }
  }
  set_unchecked(value);
}

void Param::set_from_string(const std::string& t, const std::string& full_key) const {
  nlohmann::json value;
  switch (kind) {
    case ParamKind::Real:
    case ParamKind::Integer: {
      const auto parsed = parse_double(t);
      if (!parsed)
        throw ConfigError("parameter '" + full_key + "' = '" + t + "': not a number (allowed: " + range_text() + ")");
      const double v = *parsed;
      if (kind == ParamKind::Integer && std::floor(v) == v && std::abs(v) < 9e15)
        value = static_cast<long long>(v);
      else
        value = v;
      break;
    }
    case ParamKind::Boolean:
      if (t == "true" || t == "1" || t == "on" || t == "yes") value = true;
      else if (t == "false" || t == "0" || t == "off" || t == "no") value = false;
      else throw ConfigError("parameter '" + full_key + "' = '" + t + "': not true or false");
      break;
    case ParamKind::Text:
    case ParamKind::Choice: value = t; break;
  }
  set(value, full_key);
}

Param or_zero(Param p) {
  p.zero_allowed = true;
  return p;
}

Param real(std::string key, double& ref, double min, double max, std::string unit, std::string doc) {
  Param p;
  p.key = std::move(key);
  p.kind = ParamKind::Real;
  p.unit = std::move(unit);
  p.doc = std::move(doc);
  p.min = min;
  p.max = max;
  p.get = [&ref] { return nlohmann::json(ref); };
  p.set_unchecked = [&ref](const nlohmann::json& j) { ref = j.get<double>(); };
  return p;
}

Param integer(std::string key, int& ref, int min, int max, std::string unit, std::string doc) {
  Param p;
  p.key = std::move(key);
  p.kind = ParamKind::Integer;
  p.unit = std::move(unit);
  p.doc = std::move(doc);
  p.min = min;
  p.max = max;
  p.get = [&ref] { return nlohmann::json(ref); };
  p.set_unchecked = [&ref](const nlohmann::json& j) { ref = static_cast<int>(j.get<double>()); };
  return p;
}

Param flag(std::string key, bool& ref, std::string doc) {
  Param p;
  p.key = std::move(key);
  p.kind = ParamKind::Boolean;
  p.doc = std::move(doc);
  p.get = [&ref] { return nlohmann::json(ref); };
  p.set_unchecked = [&ref](const nlohmann::json& j) { ref = j.get<bool>(); };
  return p;
}

Param text(std::string key, std::string& ref, std::string doc) {
  Param p;
  p.key = std::move(key);
  p.kind = ParamKind::Text;
  p.doc = std::move(doc);
  p.get = [&ref] { return nlohmann::json(ref); };
  p.set_unchecked = [&ref](const nlohmann::json& j) { ref = j.get<std::string>(); };
  return p;
}

}  // namespace psm
