#include "json_config.h"

#include <iterator>
#include <nlohmann/json.hpp>

#include "woc/runtime/error.h"
#include "woc/runtime/json_input.h"

namespace woc::cli {
namespace {

std::string ScalarToString(const std::string& key, const nlohmann::json& value) {
  if (value.is_string()) return value.get<std::string>();
  if (value.is_boolean()) return value.get<bool>() ? "true" : "false";
  if (value.is_number()) return value.dump();
  throw CLI::ConfigError("config key '" + key + "': expected a string, number or boolean, found " +
                         std::string(value.type_name()));
}

}  // namespace

std::string JsonConfig::to_config(const CLI::App* app, bool default_also, bool /*write_description*/,
                                  std::string /*prefix*/) const {
  nlohmann::json out = nlohmann::json::object();
  for (const CLI::Option* option : app->get_options()) {
    if (!option->get_configurable() || option->get_lnames().empty()) continue;
    const std::string& name = option->get_lnames().front();
    if (option->count() > 0) {
      const auto& results = option->results();
      out[name] = results.size() == 1 ? nlohmann::json(results.front()) : nlohmann::json(results);
    } else if (default_also && !option->get_default_str().empty()) {
      out[name] = option->get_default_str();
    }
  }
  return out.dump(2) + "\n";
}

std::vector<CLI::ConfigItem> JsonConfig::from_config(std::istream& input) const {
  nlohmann::json document;
  try {
    const std::string text(std::istreambuf_iterator<char>(input), {});
    document = ParseJson(text, {});
  } catch (const InputError& error) {
    throw CLI::ConfigError(error.reason());
  }
  if (!document.is_object()) {
    throw CLI::ConfigError(std::string("expected a JSON object of option names and values, found ") +
                           document.type_name());
  }
  std::vector<CLI::ConfigItem> items;
  for (const auto& [key, value] : document.items()) {
    CLI::ConfigItem item;
    item.parents = command_path_;
    item.name = key;
    if (value.is_array()) {
      for (const auto& element : value) item.inputs.push_back(ScalarToString(key, element));
    } else {
      item.inputs.push_back(ScalarToString(key, value));
    }
    items.push_back(std::move(item));
  }
  return items;
}

}  // namespace woc::cli
