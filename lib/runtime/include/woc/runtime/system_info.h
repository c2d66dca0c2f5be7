// A description of the machine and the libraries the runtime is built with: what `woc info`
// prints and what a bug report needs.
#pragma once

#include <nlohmann/json.hpp>

namespace woc {

// Keys: "woc" (version, commit, build type, compiler), "libraries" (name -> version of OpenCV,
// oneDNN, Eigen, nlohmann-json, nanoflann), "engines" (the inference engines this build can run
// feature networks on, name -> library and version: "opencv": "OpenCV 4.6.0", "onednn":
// "oneDNN 2.6.3"), "opencv" (parallel framework, thread count, dnn backends and targets, SIMD
// baseline and dispatch), "openmp" (OMP_WAIT_POLICY and GOMP_SPINCOUNT as this process sees
// them, "unset" when absent: how oneDNN's threads wait), "cpu" (model, hardware threads,
// features in use).
nlohmann::json DescribeRuntime();

}  // namespace woc
