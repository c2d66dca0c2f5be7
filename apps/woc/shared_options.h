// Options that several commands take, defined once so their names, help and checks agree.
#pragma once

#include <CLI/CLI.hpp>
#include <optional>

#include "woc/runtime/features/model_description.h"
#include "woc/toolkit/dataset/image_dataset.h"

namespace woc::cli {

// --engine auto|opencv|onednn, bound to `engine`; left unset, each model description's own
// "engine" applies. Another value is a usage error that lists the valid ones.
void AddEngineOption(CLI::App& app, std::optional<InferenceEngine>& engine);

// --augment none|flip, bound to `augmentation` (its value is the default); `what` says what it
// does in this command. Another value is a usage error that lists the valid ones.
void AddAugmentOption(CLI::App& app, Augmentation& augmentation, const std::string& what);

}  // namespace woc::cli
