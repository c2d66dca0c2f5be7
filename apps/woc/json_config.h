// Reads `--config FILE.json` for CLI11: a JSON object whose keys are the long option names of
// the command being run, e.g. {"threads": 2, "layer": "fc7"}. Values given on the command line
// win over the file.
//
// The file's values are set and checked here, as the file is read, so that an error names the
// file and the key rather than the flag: a wrong file is an input error (exit status 1), where a
// wrong command-line value is a usage error (2).
#pragma once

#include <CLI/CLI.hpp>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace woc::cli {

class JsonConfig : public CLI::Config {
 public:
  // The command whose options the file's keys set; known once the command line has named it.
  // Until then the keys belong to `woc` itself, which takes none.
  void SetCommand(CLI::App& app) { app_ = &app; }

  // The key that set `option`, or nullopt when the file did not set it.
  std::optional<std::string> KeyThatSet(const CLI::Option& option) const;

  std::string to_config(const CLI::App* app,
                        bool default_also,
                        bool write_description,
                        std::string prefix) const override;
  // Sets every option that the file names and the command line left unset, running its checks.
  // Throws CLI::ConfigError naming the key for an unknown key, a value that is not a scalar or
  // a list of scalars, and a value that the option refuses. Returns no items: nothing is left
  // for CLI11 to set.
  std::vector<CLI::ConfigItem> from_config(std::istream& input) const override;

 private:
  CLI::App* app_ = nullptr;
  mutable std::map<const CLI::Option*, std::string> set_by_file_;  // Option -> key.
};

}  // namespace woc::cli
