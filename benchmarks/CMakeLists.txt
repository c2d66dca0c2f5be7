# Benchmarks print figures; they never pass or fail on time. Run one with
#   build/benchmarks/<name>   (Google Benchmark flags apply, e.g. --benchmark_filter=Batch8)

# What every benchmark shares (benchmark_support.h): the reporter that keeps the runs for the
# figures printed after the table, and main(); for the feature-extraction and pipeline
# benchmarks also the source and ../shared folders and the FP32 peak measured with an FMA loop.
# Every benchmark links woc::runtime already, so the support library brings in nothing new.
add_library(woc_benchmark_support STATIC benchmark_support.cc)
target_include_directories(woc_benchmark_support PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}")
target_link_libraries(woc_benchmark_support PUBLIC woc::runtime benchmark::benchmark)
target_compile_definitions(woc_benchmark_support PRIVATE
  "WOC_DEFAULT_SOURCE_DIR=\"${PROJECT_SOURCE_DIR}\"")
woc_set_warnings(woc_benchmark_support)

# woc_add_benchmark(<name> SOURCES ... [LIBS ...])
function(woc_add_benchmark name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} woc_benchmark_support)
  woc_set_warnings(${name})
endfunction()

woc_add_benchmark(feature_cache_benchmark SOURCES feature_cache_benchmark.cc LIBS woc::toolkit)
# Per-image cost of the dataset builder's checks and hashes, against cv::imdecode.
woc_add_benchmark(dataset_benchmark SOURCES dataset_benchmark.cc LIBS woc::toolkit)
woc_add_benchmark(classification_benchmark SOURCES classification_benchmark.cc
                  LIBS woc::toolkit LIBSVM::LIBSVM)
# Feature extraction speed per engine (OpenCV dnn, oneDNN) for CaffeNet with random weights and
# Tiny Darknet, and HOG, against the FP32 peak. Writes its random caffemodel with the tests'
# protobuf encoder, so it needs the test support library.
if(TARGET woc_test_networks)
  woc_add_benchmark(feature_extraction_benchmark SOURCES feature_extraction_benchmark.cc
                    LIBS woc::runtime woc_test_networks)
endif()

# Segmentation per VGA frame on a crowded synthetic scene, against a 3-D radius-search baseline.
woc_add_benchmark(segmentation_benchmark SOURCES segmentation_benchmark.cc
                  LIBS woc::toolkit nanoflann::nanoflann)

# Table 4: ms per frame of each pipeline stage (woc::Pipeline + BundleObstacleClassifier on the
# synthetic warehouse) for HOG, and for CaffeNet with random weights and Tiny Darknet on each
# engine, against segmentation only. Writes its random caffemodel with the tests' protobuf
# encoder.
if(TARGET woc_test_networks)
  woc_add_benchmark(pipeline_benchmark SOURCES pipeline_benchmark.cc
                    LIBS woc::toolkit woc_test_networks)
endif()
