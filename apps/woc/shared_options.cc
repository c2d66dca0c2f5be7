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

}  // namespace woc::cli
