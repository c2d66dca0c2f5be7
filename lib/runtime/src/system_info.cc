#include "woc/runtime/system_info.h"

#include <Eigen/Core>
#include <fstream>
#include <nanoflann.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/dnn.hpp>
#include <sstream>
#include <cstdlib>
#include <string>

#include "woc/runtime/base/build_info.h"
#include "woc/runtime/base/json_input.h"
#include "woc/runtime/base/threading.h"
#include "woc/runtime/features/model_description.h"
#include "woc/runtime/features/onednn_network.h"

namespace woc {
namespace {

std::string DnnBackendName(int backend) {
  switch (backend) {
    case cv::dnn::DNN_BACKEND_DEFAULT:
      return "default";
    case cv::dnn::DNN_BACKEND_HALIDE:
      return "halide";
    case cv::dnn::DNN_BACKEND_INFERENCE_ENGINE:
      return "inference_engine";
    case cv::dnn::DNN_BACKEND_OPENCV:
      return "opencv";
    case cv::dnn::DNN_BACKEND_VKCOM:
      return "vulkan";
    case cv::dnn::DNN_BACKEND_CUDA:
      return "cuda";
    default:
      return "backend_" + std::to_string(backend);
  }
}

std::string DnnTargetName(int target) {
  switch (target) {
    case cv::dnn::DNN_TARGET_CPU:
      return "cpu";
    case cv::dnn::DNN_TARGET_OPENCL:
      return "opencl";
    case cv::dnn::DNN_TARGET_OPENCL_FP16:
      return "opencl_fp16";
    case cv::dnn::DNN_TARGET_MYRIAD:
      return "myriad";
    case cv::dnn::DNN_TARGET_VULKAN:
      return "vulkan";
    case cv::dnn::DNN_TARGET_FPGA:
      return "fpga";
    case cv::dnn::DNN_TARGET_CUDA:
      return "cuda";
    case cv::dnn::DNN_TARGET_CUDA_FP16:
      return "cuda_fp16";
    default:
      return "target_" + std::to_string(target);
  }
}

// Picks "Key: value" lines out of cv::getBuildInformation(), which has no structured API.
std::string BuildInformationField(const std::string& build_information, const std::string& key) {
  std::istringstream lines(build_information);
  std::string line;
  while (std::getline(lines, line)) {
    const auto start = line.find_first_not_of(' ');
    if (start == std::string::npos || line.compare(start, key.size(), key) != 0) continue;
    const auto colon = line.find(':', start + key.size());
    if (colon == std::string::npos) continue;
    const auto value = line.find_first_not_of(' ', colon + 1);
    return value == std::string::npos ? "" : line.substr(value);
  }
  return "";
}

std::string CpuModelName() {
  std::ifstream cpuinfo("/proc/cpuinfo");
  std::string line;
  while (std::getline(cpuinfo, line)) {
    if (line.rfind("model name", 0) == 0) {
      const auto colon = line.find(':');
      if (colon != std::string::npos) return line.substr(line.find_first_not_of(' ', colon + 1));
    }
  }
  return "unknown";
}

nlohmann::json CpuFeaturesInUse() {
  static const int kFeatures[] = {CV_CPU_SSE,    CV_CPU_SSE2,       CV_CPU_SSE3,  CV_CPU_SSSE3,
                                  CV_CPU_SSE4_1, CV_CPU_SSE4_2,     CV_CPU_POPCNT, CV_CPU_FP16,
                                  CV_CPU_AVX,    CV_CPU_AVX2,       CV_CPU_FMA3,  CV_CPU_AVX_512F,
                                  CV_CPU_NEON,   CV_CPU_AVX512_SKX};
  nlohmann::json features = nlohmann::json::array();
  for (const int feature : kFeatures) {
    if (cv::checkHardwareSupport(feature)) features.push_back(cv::getHardwareFeatureName(feature));
  }
  return features;
}

}  // namespace

nlohmann::json DescribeRuntime() {
  const BuildInfo& build = GetBuildInfo();
  nlohmann::json info;
  info["woc"] = {{"version", build.version},
                 {"git_commit", build.git_commit},
                 {"build_type", build.build_type},
                 {"compiler", build.compiler}};

  info["libraries"] = {
      {"opencv", cv::getVersionString()},
      {"eigen", std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) +
                    "." + std::to_string(EIGEN_MINOR_VERSION)},
      {"nlohmann_json", std::to_string(NLOHMANN_JSON_VERSION_MAJOR) + "." +
                            std::to_string(NLOHMANN_JSON_VERSION_MINOR) + "." +
                            std::to_string(NLOHMANN_JSON_VERSION_PATCH)},
      {"nanoflann", std::to_string(NANOFLANN_VERSION >> 8) + "." +
                        std::to_string((NANOFLANN_VERSION >> 4) & 0xF) + "." +
                        std::to_string(NANOFLANN_VERSION & 0xF)},
      {"onednn", OneDnnVersion()},
  };
  // Both engines are always built in; which one runs a network is each model's choice.
  info["engines"] = {
      {std::string(ToString(InferenceEngine::kOpenCv)), "OpenCV " + cv::getVersionString()},
      {std::string(ToString(InferenceEngine::kOneDnn)), "oneDNN " + OneDnnVersion()},
  };

  // How oneDNN's OpenMP threads wait between layers: the woc command sets a short spin for
  // itself unless the user chose (apps/woc/main.cc); a vehicle process sets its own.
  const auto variable = [](const char* name) {
    const char* value = std::getenv(name);
    return value != nullptr ? Utf8ForJson(value) : std::string("unset");
  };
  info["openmp"] = {{"OMP_WAIT_POLICY", variable("OMP_WAIT_POLICY")},
                    {"GOMP_SPINCOUNT", variable("GOMP_SPINCOUNT")}};

  nlohmann::json backends = nlohmann::json::array();
  for (const auto& [backend, target] : cv::dnn::getAvailableBackends()) {
    backends.push_back({{"backend", DnnBackendName(backend)}, {"target", DnnTargetName(target)}});
  }
  const std::string build_information = cv::getBuildInformation();
  info["opencv"] = {
      {"parallel_framework", BuildInformationField(build_information, "Parallel framework")},
      {"threads", cv::getNumThreads()},
      {"dnn_backends", backends},
      {"simd_baseline", BuildInformationField(build_information, "Baseline")},
      {"simd_dispatched", BuildInformationField(build_information, "Dispatched code generation")},
      {"lapack", BuildInformationField(build_information, "Lapack")},
      {"optimized_code", cv::useOptimized()},
  };

  info["cpu"] = {{"model", CpuModelName()},
                 {"hardware_threads", HardwareThreadCount()},
                 {"eigen_threads", Eigen::nbThreads()},
                 {"features_in_use", CpuFeaturesInUse()}};
  return info;
}

}  // namespace woc
