// The size filter of the paper's Table 1: which classes an obstacle of a given size can be.
// Every obstacle is reported; the classes whose ranges contain its size are the candidates the
// classifier may choose from.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

namespace woc {

// Plausible extent of one class, in metres, borders included. Width is the long side of the
// obstacle's footprint (Cluster::width_m: the minimum-area rectangle on the floor, so it does not
// grow when the obstacle is turned), height its top above the floor.
struct SizeRange {
  std::string class_name;
  double min_width_m = 0;
  double max_width_m = 0;
  double min_height_m = 0;
  double max_height_m = 0;

  bool Contains(double width_m, double height_m) const;
};

class SizeTable {
 public:
  SizeTable() = default;
  // Throws InputError when a range is empty, negative or a class appears twice.
  explicit SizeTable(std::vector<SizeRange> ranges);

  // Table 1 of the paper: forklift 1.0-4.0 x 1.0-3.0 m, pallet 0.75-1.25 x 0.12-0.9 m,
  // human 0.2-0.7 x 1.4-2.1 m (width x height).
  static SizeTable PaperTable();

  const std::vector<SizeRange>& ranges() const { return ranges_; }
  // The range of `class_name`, or nullptr when the table has none.
  const SizeRange* Find(const std::string& class_name) const;

  // Names of the classes, in table order, whose range contains the size: only classes with a
  // range (Classifier::AllowedClassIndices also allows the classes without one).
  std::vector<std::string> CandidateClasses(double width_m, double height_m) const;

  // {"forklift": {"width_m": [1.0, 4.0], "height_m": [1.0, 3.0]}, ...}. A JSON object has no
  // order: its keys (and a table read back with FromJson) come sorted by class name.
  nlohmann::json ToJson() const;
  // Parses ToJson()'s form; `source` names the file for error messages.
  static SizeTable FromJson(const nlohmann::json& json, const std::string& source);

 private:
  std::vector<SizeRange> ranges_;
};

// Parses the text of a size table file (SizeTable::ToJson's form); InputError naming `source`
// and the class for malformed JSON or a bad range, never another exception.
SizeTable ParseSizeTable(std::string_view json_text, const std::string& source);

// Reads a size table from a JSON file (ParseSizeTable). Throws IoError / InputError naming the
// file and the class.
SizeTable LoadSizeTable(const std::filesystem::path& path);

}  // namespace woc
