#include "woc/runtime/features/feature_extractor.h"

#include "woc/runtime/base/error.h"

namespace woc {

std::string ToString(const FeatureIdentity& identity) {
  std::string text = identity.model_name + "/" + identity.layer + " (" +
                     std::to_string(identity.dimension) + "-d";
  if (!identity.model_sha256.empty()) text += ", sha256 " + identity.model_sha256.substr(0, 12);
  return text + ")";
}

std::string DescribeIdentityMismatch(const FeatureIdentity& expected, const FeatureIdentity& found) {
  std::string text;
  const auto compare = [&](const char* field, const std::string& a, const std::string& b) {
    if (a == b) return;
    text += (text.empty() ? "" : "; ") + std::string(field) + ": " +
            ExpectedFound("'" + a + "'", "'" + b + "'");
  };
  compare("model_name", expected.model_name, found.model_name);
  compare("model_sha256", expected.model_sha256, found.model_sha256);
  compare("layer", expected.layer, found.layer);
  compare("preprocessing", expected.preprocessing, found.preprocessing);
  compare("dimension", std::to_string(expected.dimension), std::to_string(found.dimension));
  return text;
}

}  // namespace woc
