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

}  // namespace woc::cli
