#include "shared_options.h"

#include <string>

#include "option_checks.h"

namespace woc::cli {

void AddEngineOption(CLI::App& app, std::optional<InferenceEngine>& engine) {
  app.add_option_function<std::string>(
         "--engine",
         [&engine](const std::string& text) { engine = ParseInferenceEngine(text); },
         "Inference engine of the CNN: auto (oneDNN where it runs every layer, else OpenCV), "
         "opencv or onednn (default: the model description's \"engine\", normally auto)")
      ->check(OneOf({std::string(ToString(InferenceEngine::kAuto)),
                     std::string(ToString(InferenceEngine::kOpenCv)),
                     std::string(ToString(InferenceEngine::kOneDnn))}))
      ->type_name("ENGINE");
}

void AddAugmentOption(CLI::App& app, Augmentation& augmentation, const std::string& what) {
  app.add_option_function<std::string>(
         "--augment",
         [&augmentation](const std::string& text) { augmentation = AugmentationFromString(text); },
         what)
      ->check(OneOf(
          {std::string(ToString(Augmentation::kNone)), std::string(ToString(Augmentation::kFlip))}))
      ->default_str(std::string(ToString(augmentation)))
      ->type_name("AUGMENTATION");
}

CLI::Validator OutputFolderPath() {
  return NotEmpty("a folder (an empty path is not the current folder: write . for it)");
}

CLI::Option* AddOutFolderOption(CLI::App& app,
                                std::string& out,
                                const std::string& what,
                                bool required) {
  CLI::Option* option =
      app.add_option("--out", out, what)->check(OutputFolderPath())->type_name("FOLDER");
  if (required) option->required();
  return option;
}

void AddForceOption(CLI::App& app, bool& force) {
  app.add_flag("--force",
               force,
               "Write into an output folder that holds files woc did not write there (or "
               "another command's output); woc replaces or deletes none of them");
}

}  // namespace woc::cli
