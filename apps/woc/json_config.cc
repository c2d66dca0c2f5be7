#include "json_config.h"

#include <istream>
#include <nlohmann/json.hpp>

#include "option_checks.h"

#include "woc/runtime/base/error.h"
#include "woc/runtime/base/file_reading.h"
#include "woc/runtime/base/json_input.h"

namespace woc::cli {
namespace {

std::string KeyText(const std::string& key) { return "key '" + DescribeValue(key) + "'"; }

std::string ScalarToString(const std::string& key, const nlohmann::json& value) {
  if (value.is_string()) return value.get<std::string>();
  if (value.is_boolean()) return value.get<bool>() ? "true" : "false";
  if (value.is_number()) return value.dump();
  throw CLI::ConfigError(KeyText(key) + ": expected a string, number or boolean, found " +
                         std::string(value.type_name()));
}

std::vector<std::string> Inputs(const std::string& key, const nlohmann::json& value) {
  std::vector<std::string> inputs;
  if (value.is_array()) {
    for (const auto& element : value) inputs.push_back(ScalarToString(key, element));
  } else {
    inputs.push_back(ScalarToString(key, value));
  }
  return inputs;
}

// The file's text, at most kMaxSettingsFileBytes: the front end checked the file's size before
// CLI11 opened it, and the cap holds while reading too, should the size have lied.
std::string ReadBounded(std::istream& input) {
  std::string text;
  char chunk[1 << 16];
  while (input.read(chunk, sizeof(chunk)) || input.gcount() > 0) {
    text.append(chunk, static_cast<size_t>(input.gcount()));
    if (static_cast<int64_t>(text.size()) > kMaxSettingsFileBytes) {
      throw CLI::ConfigError(
          ExpectedFound("a file of at most " + std::to_string(kMaxSettingsFileBytes) + " bytes",
                        "more than that"));
    }
  }
  if (input.bad()) throw CLI::ConfigError("cannot read the file");
  return text;
}

// The option a key names, found as CLI11 finds a command-line name: a long option, a
// one-letter short one, or a positional.
CLI::Option* FindOption(CLI::App& app, const std::string& key) {
  CLI::Option* option = app.get_option_no_throw("--" + key);
  if (option == nullptr && key.size() == 1) option = app.get_option_no_throw("-" + key);
  if (option == nullptr) option = app.get_option_no_throw(key);
  return option;
}

// CLI11 words a refused value "<flag>: <reason>"; the file's message names the key instead.
std::string ReasonOf(const CLI::ParseError& error, const CLI::Option& option) {
  std::string text = error.what();
  const std::string flag = option.get_name() + ": ";
  if (dynamic_cast<const CLI::ValidationError*>(&error) != nullptr && text.rfind(flag, 0) == 0) {
    text.erase(0, flag.size());
  }
  return text;
}

// Sets `option` from the file as CLI11 would from the command line, checks and all.
void Apply(CLI::Option& option, const std::string& key, const std::vector<std::string>& inputs) {
  const bool flag = option.get_expected_min() == 0;  // "verbose": true
  try {
    if (flag && inputs.size() != 1) throw CLI::ConversionError("a list for a flag");
    if (flag) {
      option.add_result(option.get_flag_value(key, inputs.front()));
    } else {
      option.add_result(inputs);
    }
    option.run_callback();
  } catch (const CLI::ParseError& error) {
    if (flag) {
      const std::string found = inputs.size() == 1 ? DescribeValue(inputs.front()) : "a list";
      throw CLI::ConfigError(KeyText(key) + ": " + ExpectedFound("true or false", found));
    }
    throw CLI::ConfigError(KeyText(key) + ": " + ReasonOf(error, option));
  } catch (const Error& error) {  // An option's own callback, e.g. an enum's parser.
    throw CLI::ConfigError(KeyText(key) + ": " + error.reason());
  }
}

}  // namespace

std::optional<std::string> JsonConfig::KeyThatSet(const CLI::Option& option) const {
  const auto it = set_by_file_.find(&option);
  if (it == set_by_file_.end()) return std::nullopt;
  return it->second;
}

std::string JsonConfig::to_config(const CLI::App* app,
                                  bool default_also,
                                  bool /*write_description*/,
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
    document = ParseJson(ReadBounded(input), {});
  } catch (const InputError& error) {
    throw CLI::ConfigError(error.reason());
  }
  if (!document.is_object()) {
    throw CLI::ConfigError(
        std::string("expected a JSON object of option names and values, found ") +
        document.type_name());
  }
  WOC_CHECK(app_ != nullptr, "JsonConfig::SetCommand was not called");
  for (const auto& [key, value] : document.items()) {
    CLI::Option* option = FindOption(*app_, key);
    if (option == nullptr) {
      throw CLI::ConfigError("unknown " + KeyText(key) +
                             ": keys are the long option names of the command");
    }
    if (!option->get_configurable()) {
      throw CLI::ConfigError(KeyText(key) + ": not an option a config file can set");
    }
    const std::vector<std::string> inputs = Inputs(key, value);
    if (option->count() > 0) continue;  // Given on the command line, which wins.
    Apply(*option, key, inputs);
    set_by_file_[option] = key;
  }
  return {};
}

}  // namespace woc::cli
