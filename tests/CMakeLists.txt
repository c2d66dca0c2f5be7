# Tests mirror the source tree room by room: tests/runtime/<room> for lib/runtime/src/<room>,
# tests/toolkit/<room> for lib/toolkit/src/<room>, tests/apps for the woc command, tests/install
# for the packaged runtime. Helpers the tests share live in tests/support.
# A runtime-only build (WOC_BUILD_TOOLKIT=OFF) runs the tests that need only woc::runtime.

add_library(woc_test_support STATIC support/test_support.cc support/child_process.cc)
target_include_directories(woc_test_support PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/support")
woc_set_warnings(woc_test_support)

# Tiny Caffe / ONNX networks with known weights, written by the tests (feature extraction tests).
add_library(woc_test_networks STATIC support/tiny_networks.cc support/engine_comparison.cc)
target_include_directories(woc_test_networks PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/support")
target_link_libraries(woc_test_networks PUBLIC woc::runtime nlohmann_json::nlohmann_json GTest::gtest)
woc_set_warnings(woc_test_networks)

woc_add_test(runtime/base/error_test SOURCES runtime/base/error_test.cc LIBS woc::runtime)
woc_add_test(runtime/base/threading_test SOURCES runtime/base/threading_test.cc LIBS woc::runtime)
woc_add_test(runtime/base/log_test SOURCES runtime/base/log_test.cc LIBS woc::runtime)
woc_add_test(runtime/internal/parallel_test SOURCES runtime/internal/parallel_test.cc LIBS woc::runtime)
woc_add_test(runtime/internal/json_object_reader_test SOURCES runtime/internal/json_object_reader_test.cc
             LIBS woc::runtime)
woc_add_test(runtime/internal/stopwatch_test SOURCES runtime/internal/stopwatch_test.cc LIBS woc::runtime)
woc_add_test(runtime/base/sha256_test SOURCES runtime/base/sha256_test.cc LIBS woc::runtime)
woc_add_test(runtime/base/json_input_test SOURCES runtime/base/json_input_test.cc LIBS woc::runtime)
woc_add_test(runtime/base/names_test SOURCES runtime/base/names_test.cc LIBS woc::runtime)
woc_add_test(runtime/base/file_reading_test SOURCES runtime/base/file_reading_test.cc LIBS woc::runtime)
woc_add_test(runtime/perception/size_filter_test SOURCES runtime/perception/size_filter_test.cc LIBS woc::runtime)
woc_add_test(runtime/geometry/camera_test SOURCES runtime/geometry/camera_test.cc LIBS woc::runtime)
woc_add_test(runtime/geometry/ground_plane_test SOURCES runtime/geometry/ground_plane_test.cc LIBS woc::runtime)
woc_add_test(runtime/geometry/footprint_test SOURCES runtime/geometry/footprint_test.cc
             LIBS woc::runtime)
woc_add_test(runtime/geometry/roi_test SOURCES runtime/geometry/roi_test.cc LIBS woc::runtime)
woc_add_test(runtime/classification/linear_classifier_test SOURCES runtime/classification/linear_classifier_test.cc LIBS woc::runtime)
woc_add_test(runtime/classification/model_bundle_test SOURCES runtime/classification/model_bundle_test.cc LIBS woc::runtime)
woc_add_test(runtime/classification/classifier_test SOURCES runtime/classification/classifier_test.cc LIBS woc::runtime)
# The classifier the truck runs, so a vehicle-only build tests it too (bundles written by the runtime).
woc_add_test(runtime/classification/bundle_obstacle_classifier_test
             SOURCES runtime/classification/bundle_obstacle_classifier_test.cc LIBS woc_test_networks)
woc_add_test(runtime/features/model_description_test SOURCES runtime/features/model_description_test.cc
             LIBS woc_test_networks)
woc_add_test(runtime/features/dnn_feature_extractor_test SOURCES runtime/features/dnn_feature_extractor_test.cc
             LIBS woc_test_networks)
woc_add_test(runtime/features/onednn_network_test SOURCES runtime/features/onednn_network_test.cc
             LIBS woc_test_networks)
woc_add_test(runtime/features/hog_feature_extractor_test SOURCES runtime/features/hog_feature_extractor_test.cc
             LIBS woc::runtime)
woc_add_test(runtime/features/feature_extractor_factory_test
             SOURCES runtime/features/feature_extractor_factory_test.cc LIBS woc_test_networks)
woc_add_test(runtime/features/feature_pooling_test SOURCES runtime/features/feature_pooling_test.cc LIBS woc::runtime)
woc_add_test(runtime/features/tiny_darknet_test SOURCES runtime/features/tiny_darknet_test.cc LIBS woc_test_networks)
woc_add_test(runtime/features/squeezenet_test SOURCES runtime/features/squeezenet_test.cc LIBS woc_test_networks)
woc_add_test(runtime/base/utf8_for_json_test SOURCES runtime/base/utf8_for_json_test.cc LIBS woc::runtime)
woc_add_test(runtime/features/int8_calibration_test SOURCES runtime/features/int8_calibration_test.cc LIBS woc::runtime)
woc_add_test(runtime/features/onednn_threads_test SOURCES runtime/features/onednn_threads_test.cc
             LIBS woc::runtime)
woc_add_test(runtime/internal/assignment_test SOURCES runtime/internal/assignment_test.cc LIBS woc::runtime)
woc_add_test(runtime/perception/tracker_test SOURCES runtime/perception/tracker_test.cc LIBS woc::runtime)

# The configure-time oneDNN version check on fake headers.
add_test(NAME cmake/onednn_version_test
         COMMAND "${CMAKE_COMMAND}" -DMODULE_DIR=${PROJECT_SOURCE_DIR}/cmake
                 -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/onednn_version_test
                 -P "${CMAKE_CURRENT_SOURCE_DIR}/cmake/onednn_version_test.cmake")

# Installs the runtime into a scratch prefix and builds a small vehicle-side project against it.
add_test(NAME install/consumer_test
         COMMAND "${CMAKE_COMMAND}"
                 -DBUILD_DIR=${PROJECT_BINARY_DIR}
                 -DCONSUMER_DIR=${CMAKE_CURRENT_SOURCE_DIR}/install/consumer
                 -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_consumer
                 -DGENERATOR=${CMAKE_GENERATOR}
                 -DSANITIZE=${WOC_SANITIZE}
                 -P "${CMAKE_CURRENT_SOURCE_DIR}/install/consumer_test.cmake")
set_tests_properties(install/consumer_test PROPERTIES TIMEOUT 600)

# The segmentation and pipeline tests render their depth frames with woc::synthetic's ray caster,
# which needs only the runtime, so they run in a runtime-only build too.
woc_add_test(runtime/perception/depth_segmentation_test SOURCES runtime/perception/depth_segmentation_test.cc
             LIBS woc::synthetic)
woc_add_test(runtime/perception/pipeline_test SOURCES runtime/perception/pipeline_test.cc LIBS woc::synthetic)
woc_add_test(runtime/perception/floor_tracking_test SOURCES runtime/perception/floor_tracking_test.cc
             LIBS woc::synthetic)
# Two pipelines on two threads against a serial run (the thread contract; run under TSan too).
woc_add_test(runtime/classification/pipeline_threads_test
             SOURCES runtime/classification/pipeline_threads_test.cc
             LIBS woc::synthetic woc_test_networks)
# From a bundle to a pipeline in one call, on rendered frames (HOG bundles: no network files).
woc_add_test(runtime/classification/bundle_pipeline_test
             SOURCES runtime/classification/bundle_pipeline_test.cc LIBS woc::synthetic)
# The segmentation's phases one by one, through the runtime's private header (named from src/).
woc_add_test(runtime/perception/depth_segmentation_phases_test
             SOURCES runtime/perception/depth_segmentation_phases_test.cc LIBS woc::runtime)
target_include_directories(runtime_perception_depth_segmentation_phases_test PRIVATE
  "${PROJECT_SOURCE_DIR}/lib/runtime/src")

# Everything below links woc::toolkit or runs the woc command.
if(NOT WOC_BUILD_TOOLKIT)
  return()
endif()

# A loopback HTTP server with faults, for the download tests (support/http_test_server.h).
add_library(woc_test_http STATIC support/http_test_server.cc)
target_include_directories(woc_test_http PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/support")
woc_set_warnings(woc_test_http)

woc_add_test(toolkit/support/atomic_file_test SOURCES toolkit/support/atomic_file_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/support/output_folder_test SOURCES toolkit/support/output_folder_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/dataset/manifest_test SOURCES toolkit/dataset/manifest_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/support/deep_json_test SOURCES toolkit/support/deep_json_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/dataset/importers_test SOURCES toolkit/dataset/importers_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/support/tar_reader_test SOURCES toolkit/support/tar_reader_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/support/summary_partial_test SOURCES toolkit/support/summary_partial_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/dataset/shipped_manifests_test SOURCES toolkit/dataset/shipped_manifests_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/parser_property_test
             SOURCES toolkit/parser_property_test.cc fuzz/parser_fuzz_entries.cc LIBS woc::toolkit)
target_include_directories(toolkit_parser_property_test PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/fuzz")
woc_add_test(toolkit/support/progress_test SOURCES toolkit/support/progress_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/support/interrupt_handler_test SOURCES toolkit/support/interrupt_handler_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/detection/recording_test SOURCES toolkit/detection/recording_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/detection/teach_in_test SOURCES toolkit/detection/teach_in_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/detection/detection_matching_test SOURCES toolkit/detection/detection_matching_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/detection/tracking_metrics_test SOURCES toolkit/detection/tracking_metrics_test.cc
  LIBS woc::toolkit)
woc_add_test(toolkit/detection/synthetic_warehouse_test SOURCES toolkit/detection/synthetic_warehouse_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/training/svm_training_test SOURCES toolkit/training/svm_training_test.cc
             LIBS woc::toolkit LIBSVM::LIBSVM opencv_ml)
woc_add_test(toolkit/training/evaluation_test SOURCES toolkit/training/evaluation_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/training/html_report_test SOURCES toolkit/training/html_report_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/training/run_comparison_test SOURCES toolkit/training/run_comparison_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/detection/detection_html_test SOURCES toolkit/detection/detection_html_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/detection/drive_pictures_test SOURCES toolkit/detection/drive_pictures_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/support/html_page_test SOURCES toolkit/support/html_page_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/experiments/reproduction_test SOURCES toolkit/experiments/reproduction_test.cc
             LIBS woc::toolkit woc_test_networks)
woc_add_test(toolkit/experiments/demo_test SOURCES toolkit/experiments/demo_test.cc LIBS woc::toolkit woc_test_networks)
woc_add_test(toolkit/training/bundle_export_test SOURCES toolkit/training/bundle_export_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/training/real_crops_training_test SOURCES toolkit/training/real_crops_training_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/features/engine_equivalence_test SOURCES toolkit/features/engine_equivalence_test.cc
             LIBS woc::toolkit woc_test_networks)
woc_add_test(toolkit/dataset/image_dataset_test SOURCES toolkit/dataset/image_dataset_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/dataset/dataset_index_stream_test SOURCES toolkit/dataset/dataset_index_stream_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/support/csv_reader_test SOURCES toolkit/support/csv_reader_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/features/recipe_set_test SOURCES toolkit/features/recipe_set_test.cc
             LIBS woc::toolkit woc_test_networks)
# The kill-and-resume tests run feature_cache_helper (ExtractFeatures with a slow fake extractor)
# as a child process and SIGKILL it.
add_executable(feature_cache_helper toolkit/features/feature_cache_helper.cc)
target_link_libraries(feature_cache_helper PRIVATE woc::toolkit)
target_include_directories(feature_cache_helper PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/support")
woc_set_warnings(feature_cache_helper)
woc_add_test(toolkit/features/feature_cache_test SOURCES toolkit/features/feature_cache_test.cc
             LIBS woc::toolkit hdf5::hdf5)
target_compile_definitions(toolkit_features_feature_cache_test PRIVATE
  "WOC_FEATURE_CACHE_HELPER=\"$<TARGET_FILE:feature_cache_helper>\"")
add_dependencies(toolkit_features_feature_cache_test feature_cache_helper)
woc_add_test(toolkit/support/system_info_test SOURCES toolkit/support/system_info_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/features/model_check_test SOURCES toolkit/features/model_check_test.cc
             LIBS woc::toolkit woc_test_networks)
woc_add_test(toolkit/features/model_fetch_test SOURCES toolkit/features/model_fetch_test.cc
             LIBS woc::toolkit woc_test_http)
woc_add_test(toolkit/support/image_check_test SOURCES toolkit/support/image_check_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/dataset/perceptual_hash_test SOURCES toolkit/dataset/perceptual_hash_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/dataset/hamming_index_test SOURCES toolkit/dataset/hamming_index_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/support/http_download_test SOURCES toolkit/support/http_download_test.cc
             LIBS woc::toolkit woc_test_http)
woc_add_test(toolkit/dataset/fetch_test SOURCES toolkit/dataset/fetch_test.cc LIBS woc::toolkit woc_test_http)
woc_add_test(toolkit/dataset/dataset_build_test SOURCES toolkit/dataset/dataset_build_test.cc
             LIBS woc::toolkit woc_test_http)

woc_add_test(apps/cli_test SOURCES apps/cli_test.cc LIBS woc_cli)
woc_add_test(apps/option_errors_test SOURCES apps/option_errors_test.cc LIBS woc_cli)
woc_add_test(apps/dataset_command_test SOURCES apps/dataset_command_test.cc LIBS woc::toolkit)
woc_add_test(apps/dataset_fetch_command_test SOURCES apps/dataset_fetch_command_test.cc
             LIBS woc::toolkit woc_test_http)
woc_add_test(apps/features_command_test SOURCES apps/features_command_test.cc
             LIBS woc::toolkit woc_test_networks)
woc_add_test(apps/woc_binary_test SOURCES apps/woc_binary_test.cc LIBS woc::runtime)
woc_add_test(apps/model_command_test SOURCES apps/model_command_test.cc
             LIBS woc_test_networks woc_test_http)
woc_add_test(apps/model_search_path_test SOURCES apps/model_search_path_test.cc)
woc_add_test(apps/train_eval_export_test SOURCES apps/train_eval_export_test.cc LIBS woc::toolkit)
woc_add_test(apps/detect_command_test SOURCES apps/detect_command_test.cc
             LIBS woc::toolkit woc_test_networks)
woc_add_test(apps/detect_floor_test SOURCES apps/detect_floor_test.cc LIBS woc::toolkit woc::synthetic)
woc_add_test(apps/track_command_test SOURCES apps/track_command_test.cc LIBS woc::toolkit)
woc_add_test(apps/drive_pictures_command_test SOURCES apps/drive_pictures_command_test.cc
             LIBS woc::toolkit)
woc_add_test(apps/calibrate_command_test SOURCES apps/calibrate_command_test.cc
             LIBS woc::toolkit)
woc_add_test(apps/real_recording_test SOURCES apps/real_recording_test.cc LIBS woc::toolkit)
woc_add_test(apps/demo_reproduce_command_test SOURCES apps/demo_reproduce_command_test.cc
             LIBS woc::toolkit)
woc_add_test(apps/report_command_test SOURCES apps/report_command_test.cc LIBS woc::toolkit)
woc_add_test(apps/non_utf8_paths_test SOURCES apps/non_utf8_paths_test.cc LIBS woc::toolkit)
woc_add_test(apps/hostile_input_test SOURCES apps/hostile_input_test.cc LIBS woc::toolkit)

# Real-browser tests: the pages woc writes, opened in headless Chromium through chromedriver by a
# small WebDriver client (browser/webdriver.py, Python's standard library only). They exit 77,
# reported as skipped, where chromium or chromedriver is not installed. Each keeps its run and
# screenshots in build/tests/browser/<name>/ (and copies the screenshots to $WOC_SCREENS_DIR).
find_program(WOC_PYTHON3 python3)
if(WOC_PYTHON3)
  foreach(page review_page report_page compare_page)
    add_test(NAME browser/${page}_test
             COMMAND "${WOC_PYTHON3}" "${CMAKE_CURRENT_SOURCE_DIR}/browser/${page}_test.py"
                     --woc $<TARGET_FILE:woc> --out "${CMAKE_CURRENT_BINARY_DIR}/browser/${page}")
    set_tests_properties(browser/${page}_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600
                         LABELS browser)
  endforeach()
else()
  message(STATUS "python3 not found: the browser tests (tests/browser) are not registered")
endif()

if(WOC_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
