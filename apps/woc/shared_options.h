// Options that several commands take, defined once so their names, help and checks agree.
#pragma once

#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "option_checks.h"

#include "woc/runtime/features/model_description.h"
#include "woc/toolkit/dataset/image_dataset.h"

namespace woc::cli {

// --engine auto|opencv|onednn, bound to `engine`; left unset, each model description's own
// "engine" applies. Another value is a usage error that lists the valid ones.
void AddEngineOption(CLI::App& app, std::optional<InferenceEngine>& engine);

// --augment none|flip, bound to `augmentation` (its value is the default); `what` says what it
// does in this command. Another value is a usage error that lists the valid ones.
void AddAugmentOption(CLI::App& app, Augmentation& augmentation, const std::string& what);

// An output folder's path: anything but empty, which would silently mean the current folder.
CLI::Validator OutputFolderPath();

// --out FOLDER, bound to `out`: required unless `required` is false; an empty path is refused
// (exit 2, naming the flag) rather than read as the current folder.
CLI::Option* AddOutFolderOption(CLI::App& app,
                                std::string& out,
                                const std::string& what,
                                bool required = true);

// --force: write into an output folder that holds files woc did not write there; they are kept
// (output_folder.h).
void AddForceOption(CLI::App& app, bool& force);

// --connect-timeout, --stall-timeout and --attempts of every command that downloads, with one
// rule each, bound to the fields of that command's options struct (whose values are the
// defaults --help shows): connect_timeout_seconds, stall_timeout_seconds, attempts.
template <typename DownloadOptions>
void AddDownloadOptions(CLI::App& app, DownloadOptions& options) {
  app.add_option("--connect-timeout",
                 options.connect_timeout_seconds,
                 "Give up on a host that does not accept a connection within this time (s)")
      ->check(Between(1, 3600, "a time in seconds"))
      ->capture_default_str();
  app.add_option("--stall-timeout",
                 options.stall_timeout_seconds,
                 "Give up on a transfer that receives less than 1 byte/s for this long (s)")
      ->check(Between(1, 3600, "a time in whole seconds"))
      ->capture_default_str();
  app.add_option("--attempts",
                 options.attempts,
                 "Tries per file for 429, 5xx and dropped connections; each retry resumes the "
                 "partial download where the server allows")
      ->check(Between(1, 100, "an attempt count"))
      ->capture_default_str();
}

}  // namespace woc::cli
