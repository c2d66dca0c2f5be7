#include "woc/runtime/perception/size_filter.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include "woc/internal/json_object_reader.h"
#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"

namespace woc {
namespace {

std::pair<double, double> ParseInterval(const nlohmann::json& value, const std::string& source,
                                        const std::string& record) {
  if (!value.is_array() || value.size() != 2 || !value[0].is_number() || !value[1].is_number()) {
    throw InputError(ExpectedFound("[min, max] in metres", DescribeJson(value)), {source, 0, record});
  }
  return {value[0].get<double>(), value[1].get<double>()};
}

void CheckRange(const SizeRange& range, const std::string& source) {
  const std::string record = "class '" + range.class_name + "'";
  if (range.class_name.empty()) throw InputError("a size range has no class name", {source});
  const double values[] = {range.min_width_m, range.max_width_m, range.min_height_m,
                           range.max_height_m};
  for (const double v : values) {
    if (!std::isfinite(v) || v < 0) {
      throw InputError(ExpectedFound("sizes >= 0 m", std::to_string(v)), {source, 0, record});
    }
  }
  if (range.min_width_m > range.max_width_m || range.min_height_m > range.max_height_m) {
    throw InputError("minimum above maximum", {source, 0, record});
  }
}

}  // namespace

bool SizeRange::Contains(double width_m, double height_m) const {
  return width_m >= min_width_m && width_m <= max_width_m && height_m >= min_height_m &&
         height_m <= max_height_m;
}

SizeTable::SizeTable(std::vector<SizeRange> ranges) : ranges_(std::move(ranges)) {
  for (size_t i = 0; i < ranges_.size(); ++i) {
    CheckRange(ranges_[i], "size table");
    for (size_t j = 0; j < i; ++j) {
      if (ranges_[j].class_name == ranges_[i].class_name) {
        throw InputError("class '" + ranges_[i].class_name + "' appears twice", {"size table"});
      }
    }
  }
}

SizeTable SizeTable::PaperTable() {
  return SizeTable({{"forklift", 1.0, 4.0, 1.0, 3.0},
                    {"pallet", 0.75, 1.25, 0.12, 0.9},
                    {"human", 0.2, 0.7, 1.4, 2.1}});
}

const SizeRange* SizeTable::Find(const std::string& class_name) const {
  for (const SizeRange& range : ranges_) {
    if (range.class_name == class_name) return &range;
  }
  return nullptr;
}

std::vector<std::string> SizeTable::CandidateClasses(double width_m, double height_m) const {
  std::vector<std::string> classes;
  for (const SizeRange& range : ranges_) {
    if (range.Contains(width_m, height_m)) classes.push_back(range.class_name);
  }
  return classes;
}

nlohmann::json SizeTable::ToJson() const {
  nlohmann::json json = nlohmann::json::object();
  for (const SizeRange& range : ranges_) {
    json[range.class_name] = {{"width_m", {range.min_width_m, range.max_width_m}},
                              {"height_m", {range.min_height_m, range.max_height_m}}};
  }
  return json;
}

SizeTable SizeTable::FromJson(const nlohmann::json& json, const std::string& source) {
  if (!json.is_object()) {
    throw InputError(ExpectedFound("an object of class -> {width_m, height_m}", json.type_name()),
                     {source});
  }
  std::vector<SizeRange> ranges;
  for (const auto& [name, entry] : json.items()) {
    const std::string record = "class '" + name + "'";
    const internal::ObjectReader reader(entry, {source, 0, record});
    SizeRange range;
    range.class_name = name;
    std::tie(range.min_width_m, range.max_width_m) =
        ParseInterval(reader.Required("width_m"), source, reader.Child("width_m"));
    std::tie(range.min_height_m, range.max_height_m) =
        ParseInterval(reader.Required("height_m"), source, reader.Child("height_m"));
    CheckRange(range, source);
    ranges.push_back(range);
  }
  return SizeTable(std::move(ranges));
}

SizeTable ParseSizeTable(std::string_view json_text, const std::string& source) {
  return SizeTable::FromJson(ParseJson(json_text, {source}), source);
}

SizeTable LoadSizeTable(const std::filesystem::path& path) {
  return ParseSizeTable(ReadFile(path, kMaxSizeTableBytes), path.string());
}

}  // namespace woc
