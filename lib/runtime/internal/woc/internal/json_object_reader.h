// Typed reading of the JSON objects in woc's files (model descriptions, bundle manifests,
// calibrations), with errors that name the file and the key path, and the tables that turn an
// enumeration into its JSON name and back. Internal: not installed (see ARCHITECTURE.md,
// "Internal support").
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "woc/runtime/base/error.h"

namespace woc::internal {

// "an object", "an array", "a string", "a boolean", "an integer", "a number" or "null": the
// kind of a JSON value, as "found ..." in a message says it.
std::string JsonTypeName(const nlohmann::json& value);

// The names of an enumeration's values in files and on the command line, both ways:
//   constexpr EnumNames<Colour, 2> kColourNames{{{Colour::kRed, "red"}, {Colour::kBlue, "blue"}}};
template <typename Enum, size_t N>
struct EnumNames {
  std::pair<Enum, std::string_view> entries[N];

  // The name of `value`, or "?" for a value that is not in the table (a bug in the caller).
  std::string_view Name(Enum value) const {
    for (const auto& [entry, name] : entries) {
      if (entry == value) return name;
    }
    return "?";
  }

  // The names in table order, as "red | blue".
  std::string ValidList() const {
    std::string list;
    for (const auto& entry : entries) {
      if (!list.empty()) list += " | ";
      list += entry.second;
    }
    return list;
  }

  // The value named `text` (exact, case-sensitive). Otherwise throws InputError
  // "expected <what> (red | blue), found \"<text>\"" without a location.
  Enum Parse(std::string_view text, std::string_view what) const {
    for (const auto& [entry, name] : entries) {
      if (name == text) return entry;
    }
    throw InputError(ExpectedFound(std::string(what) + " (" + ValidList() + ")",
                                   "\"" + std::string(text) + "\""));
  }
};

// Reads one JSON object. Every error is an InputError at the reader's file and line with the
// key path as the record ("layers[2].pooling"). `name` arguments are keys of this object;
// `key` arguments are whole paths, as Child() makes them.
//
// The reader keeps a reference to `value`, which must outlive it.
class ObjectReader {
 public:
  // An object that may hold keys other than those read (a format newer woc versions extend).
  // `where.record` is the object's own key path ("" for the whole document). Throws
  // "expected an object, found ..." when `value` is not an object.
  ObjectReader(const nlohmann::json& value, ErrorContext where);

  // An object that may hold only `valid_keys` (so a typo is refused, not ignored): throws
  // "unknown key (valid keys here: a, b)" at the first other key, as well as the above.
  ObjectReader(const nlohmann::json& value,
               ErrorContext where,
               std::vector<std::string> valid_keys);

  // Throws InputError(reason) at key path `key`.
  [[noreturn]] void Fail(const std::string& key, const std::string& reason) const;

  // The file and line of this object with `key` as the record, for errors thrown elsewhere.
  ErrorContext Where(const std::string& key) const;

  // The key path of this object's member `name` ("input.width"; "width" at the top).
  std::string Child(const std::string& name) const;

  bool Has(const std::string& name) const;

  // The member `name`; throws "missing key" when it is absent.
  const nlohmann::json& Required(const std::string& name) const;

  // The member `name`, which must be an array ("expected an array, found ...").
  const nlohmann::json& Array(const std::string& name) const;

  // A reader for the member `name`, which must be an object; with `valid_keys`, only those.
  ObjectReader Object(const std::string& name) const;
  ObjectReader Object(const std::string& name, std::vector<std::string> valid_keys) const;

  // The string `name`. When `required` is false, an absent key gives "" (a present key must
  // still hold a string).
  std::string String(const std::string& name, bool required) const;

  bool Boolean(const std::string& name) const;  // "expected true or false, found ..."

  // The integer `name` in [min, max]. A number written with a fraction or an exponent (2.0,
  // 1e3) is not an integer; one beyond int64's range is refused as outside [min, max].
  int64_t Integer(const std::string& name,
                  int64_t min = std::numeric_limits<int64_t>::min(),
                  int64_t max = std::numeric_limits<int64_t>::max()) const;

  // The finite number `name` (an integer or not).
  double Number(const std::string& name) const;
  // `value` (an array element, say) as a finite number, failing at `key`.
  double NumberAt(const nlohmann::json& value, const std::string& key) const;

  // The string `name` as a value of `names`; an unknown name is refused with the valid ones.
  template <typename Enum, size_t N>
  Enum ParseEnum(const std::string& name,
                 const EnumNames<Enum, N>& names,
                 std::string_view what) const {
    const std::string text = String(name, true);
    try {
      return names.Parse(text, what);
    } catch (const InputError& error) {
      Fail(Child(name), error.reason());
    }
  }

  const nlohmann::json& value() const { return value_; }
  const std::string& key() const { return where_.record; }
  const std::string& source() const { return where_.file; }

 private:
  const nlohmann::json& value_;
  ErrorContext where_;
};

}  // namespace woc::internal
