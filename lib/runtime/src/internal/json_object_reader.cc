#include "woc/internal/json_object_reader.h"

#include <algorithm>
#include <cmath>

#include "woc/runtime/base/json_input.h"

namespace woc::internal {

using Json = nlohmann::json;

std::string JsonTypeName(const Json& value) {
  switch (value.type()) {
    case Json::value_t::null:
      return "null";
    case Json::value_t::object:
      return "an object";
    case Json::value_t::array:
      return "an array";
    case Json::value_t::string:
      return "a string";
    case Json::value_t::boolean:
      return "a boolean";
    case Json::value_t::number_integer:
    case Json::value_t::number_unsigned:
      return "an integer";
    case Json::value_t::number_float:
      return "a number";
    default:
      return "a value";
  }
}

ObjectReader::ObjectReader(const Json& value, ErrorContext where)
    : value_(value), where_(std::move(where)) {
  if (!value_.is_object()) Fail(key(), ExpectedFound("an object", JsonTypeName(value_)));
}

ObjectReader::ObjectReader(const Json& value,
                           ErrorContext where,
                           std::vector<std::string> valid_keys)
    : ObjectReader(value, std::move(where)) {
  for (const auto& item : value_.items()) {
    if (std::find(valid_keys.begin(), valid_keys.end(), item.key()) == valid_keys.end()) {
      std::string valid;
      for (const std::string& name : valid_keys) valid += (valid.empty() ? "" : ", ") + name;
      Fail(Child(item.key()), "unknown key (valid keys here: " + valid + ")");
    }
  }
}

void ObjectReader::Fail(const std::string& key, const std::string& reason) const {
  throw InputError(reason, Where(key));
}

ErrorContext ObjectReader::Where(const std::string& key) const {
  return ErrorContext(where_.file, where_.line, key);
}

std::string ObjectReader::Child(const std::string& name) const {
  return key().empty() ? name : key() + "." + name;
}

bool ObjectReader::Has(const std::string& name) const { return value_.contains(name); }

const Json& ObjectReader::Required(const std::string& name) const {
  const auto it = value_.find(name);
  if (it == value_.end()) Fail(Child(name), "missing key");
  return *it;
}

const Json& ObjectReader::Array(const std::string& name) const {
  const Json& value = Required(name);
  if (!value.is_array()) Fail(Child(name), ExpectedFound("an array", JsonTypeName(value)));
  return value;
}

ObjectReader ObjectReader::Object(const std::string& name) const {
  return ObjectReader(Required(name), Where(Child(name)));
}

ObjectReader ObjectReader::Object(const std::string& name,
                                  std::vector<std::string> valid_keys) const {
  return ObjectReader(Required(name), Where(Child(name)), std::move(valid_keys));
}

std::string ObjectReader::String(const std::string& name, bool required) const {
  if (!required && !Has(name)) return {};
  const Json& value = Required(name);
  if (!value.is_string()) {
    Fail(Child(name), ExpectedFound("a string", JsonTypeName(value) + " " + DescribeJson(value)));
  }
  return value.get<std::string>();
}

bool ObjectReader::Boolean(const std::string& name) const {
  const Json& value = Required(name);
  if (!value.is_boolean()) {
    Fail(Child(name),
         ExpectedFound("true or false", JsonTypeName(value) + " " + DescribeJson(value)));
  }
  return value.get<bool>();
}

int64_t ObjectReader::Integer(const std::string& name, int64_t min, int64_t max) const {
  const Json& value = Required(name);
  if (!value.is_number_integer()) {
    Fail(Child(name), ExpectedFound("an integer", JsonTypeName(value) + " " + DescribeJson(value)));
  }
  // get<int64_t>() would wrap an unsigned value above int64's maximum to a negative one.
  const bool fits = value.is_number_unsigned()
                        ? max >= 0 && value.get<uint64_t>() <= static_cast<uint64_t>(max) &&
                              (min <= 0 || value.get<uint64_t>() >= static_cast<uint64_t>(min))
                        : value.get<int64_t>() >= min && value.get<int64_t>() <= max;
  if (!fits) {
    Fail(Child(name),
         ExpectedFound("an integer in [" + std::to_string(min) + ", " + std::to_string(max) + "]",
                       DescribeJson(value)));
  }
  return value.get<int64_t>();
}

double ObjectReader::Number(const std::string& name) const {
  return NumberAt(Required(name), Child(name));
}

double ObjectReader::NumberAt(const Json& value, const std::string& key) const {
  if (!value.is_number() || !std::isfinite(value.get<double>())) {
    Fail(key, ExpectedFound("a finite number", JsonTypeName(value) + " " + DescribeJson(value)));
  }
  return value.get<double>();
}

}  // namespace woc::internal
