// Options that several commands take, defined once so their names, help and checks agree.
#pragma once

#include <CLI/CLI.hpp>
#include <optional>

#include "woc/runtime/model_description.h"

namespace woc::cli {

// --engine auto|opencv|onednn, bound to `engine`; left unset, each model description's own
// "engine" applies. Another value is a usage error that lists the valid ones.
void AddEngineOption(CLI::App& app, std::optional<InferenceEngine>& engine);

}  // namespace woc::cli
