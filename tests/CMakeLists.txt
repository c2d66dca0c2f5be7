# Tests mirror the source tree: tests/runtime for lib/runtime, tests/toolkit for lib/toolkit,
# tests/apps for the woc command, tests/install for the packaged runtime.
# A runtime-only build (WOC_BUILD_TOOLKIT=OFF) runs the tests that need only woc::runtime.

add_library(woc_test_support STATIC support/test_support.cc)
target_include_directories(woc_test_support PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/support")
woc_set_warnings(woc_test_support)

# Tiny Caffe / ONNX networks with known weights, written by the tests (feature extraction tests).
add_library(woc_test_networks STATIC support/tiny_networks.cc support/engine_comparison.cc)
target_include_directories(woc_test_networks PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/support")
target_link_libraries(woc_test_networks PUBLIC woc::runtime nlohmann_json::nlohmann_json GTest::gtest)
woc_set_warnings(woc_test_networks)

woc_add_test(runtime/error_test SOURCES runtime/error_test.cc LIBS woc::runtime)
woc_add_test(runtime/threading_test SOURCES runtime/threading_test.cc LIBS woc::runtime)
woc_add_test(runtime/parallel_test SOURCES runtime/parallel_test.cc LIBS woc::runtime)
woc_add_test(runtime/json_object_reader_test SOURCES runtime/json_object_reader_test.cc
             LIBS woc::runtime)
woc_add_test(runtime/stopwatch_test SOURCES runtime/stopwatch_test.cc LIBS woc::runtime)
woc_add_test(runtime/sha256_test SOURCES runtime/sha256_test.cc LIBS woc::runtime)
woc_add_test(runtime/json_input_test SOURCES runtime/json_input_test.cc LIBS woc::runtime)
woc_add_test(runtime/names_test SOURCES runtime/names_test.cc LIBS woc::runtime)
woc_add_test(runtime/file_reading_test SOURCES runtime/file_reading_test.cc LIBS woc::runtime)
woc_add_test(runtime/size_filter_test SOURCES runtime/size_filter_test.cc LIBS woc::runtime)
woc_add_test(runtime/camera_test SOURCES runtime/camera_test.cc LIBS woc::runtime)
woc_add_test(runtime/ground_plane_test SOURCES runtime/ground_plane_test.cc LIBS woc::runtime)
woc_add_test(runtime/roi_test SOURCES runtime/roi_test.cc LIBS woc::runtime)
woc_add_test(runtime/linear_classifier_test SOURCES runtime/linear_classifier_test.cc LIBS woc::runtime)
woc_add_test(runtime/model_bundle_test SOURCES runtime/model_bundle_test.cc LIBS woc::runtime)
woc_add_test(runtime/classifier_test SOURCES runtime/classifier_test.cc LIBS woc::runtime)
woc_add_test(runtime/model_description_test SOURCES runtime/model_description_test.cc
             LIBS woc_test_networks)
woc_add_test(runtime/dnn_feature_extractor_test SOURCES runtime/dnn_feature_extractor_test.cc
             LIBS woc_test_networks)
woc_add_test(runtime/onednn_network_test SOURCES runtime/onednn_network_test.cc
             LIBS woc_test_networks)
woc_add_test(runtime/hog_feature_extractor_test SOURCES runtime/hog_feature_extractor_test.cc
             LIBS woc::runtime)
woc_add_test(runtime/feature_extractor_factory_test
             SOURCES runtime/feature_extractor_factory_test.cc LIBS woc_test_networks)
woc_add_test(runtime/feature_pooling_test SOURCES runtime/feature_pooling_test.cc LIBS woc::runtime)
woc_add_test(runtime/tiny_darknet_test SOURCES runtime/tiny_darknet_test.cc LIBS woc_test_networks)
woc_add_test(runtime/utf8_for_json_test SOURCES runtime/utf8_for_json_test.cc LIBS woc::runtime)
woc_add_test(runtime/int8_calibration_test SOURCES runtime/int8_calibration_test.cc LIBS woc::runtime)
woc_add_test(runtime/assignment_test SOURCES runtime/assignment_test.cc LIBS woc::runtime)
woc_add_test(runtime/tracker_test SOURCES runtime/tracker_test.cc LIBS woc::runtime)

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
woc_add_test(runtime/depth_segmentation_test SOURCES runtime/depth_segmentation_test.cc
             LIBS woc::synthetic)
woc_add_test(runtime/pipeline_test SOURCES runtime/pipeline_test.cc LIBS woc::synthetic)

# Everything below links woc::toolkit or runs the woc command.
if(NOT WOC_BUILD_TOOLKIT)
  return()
endif()

# A loopback HTTP server with faults, for the download tests (support/http_test_server.h).
add_library(woc_test_http STATIC support/http_test_server.cc)
target_include_directories(woc_test_http PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/support")
woc_set_warnings(woc_test_http)

woc_add_test(runtime/bundle_obstacle_classifier_test SOURCES runtime/bundle_obstacle_classifier_test.cc
             LIBS woc::toolkit woc_test_networks)

woc_add_test(toolkit/atomic_file_test SOURCES toolkit/atomic_file_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/manifest_test SOURCES toolkit/manifest_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/deep_json_test SOURCES toolkit/deep_json_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/importers_test SOURCES toolkit/importers_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/tar_reader_test SOURCES toolkit/tar_reader_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/summary_partial_test SOURCES toolkit/summary_partial_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/shipped_manifests_test SOURCES toolkit/shipped_manifests_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/parser_property_test
             SOURCES toolkit/parser_property_test.cc fuzz/parser_fuzz_entries.cc LIBS woc::toolkit)
target_include_directories(toolkit_parser_property_test PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/fuzz")
woc_add_test(toolkit/progress_test SOURCES toolkit/progress_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/recording_test SOURCES toolkit/recording_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/teach_in_test SOURCES toolkit/teach_in_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/detection_matching_test SOURCES toolkit/detection_matching_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/tracking_metrics_test SOURCES toolkit/tracking_metrics_test.cc
  LIBS woc::toolkit)
woc_add_test(toolkit/synthetic_warehouse_test SOURCES toolkit/synthetic_warehouse_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/svm_training_test SOURCES toolkit/svm_training_test.cc
             LIBS woc::toolkit LIBSVM::LIBSVM opencv_ml)
woc_add_test(toolkit/evaluation_test SOURCES toolkit/evaluation_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/reproduction_test SOURCES toolkit/reproduction_test.cc
             LIBS woc::toolkit woc_test_networks)
woc_add_test(toolkit/demo_test SOURCES toolkit/demo_test.cc LIBS woc::toolkit woc_test_networks)
woc_add_test(toolkit/bundle_export_test SOURCES toolkit/bundle_export_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/real_crops_training_test SOURCES toolkit/real_crops_training_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/engine_equivalence_test SOURCES toolkit/engine_equivalence_test.cc
             LIBS woc::toolkit woc_test_networks)
woc_add_test(toolkit/image_dataset_test SOURCES toolkit/image_dataset_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/csv_reader_test SOURCES toolkit/csv_reader_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/recipe_set_test SOURCES toolkit/recipe_set_test.cc
             LIBS woc::toolkit woc_test_networks)
# The kill-and-resume tests run feature_cache_helper (ExtractFeatures with a slow fake extractor)
# as a child process and SIGKILL it.
add_executable(feature_cache_helper toolkit/feature_cache_helper.cc)
target_link_libraries(feature_cache_helper PRIVATE woc::toolkit)
woc_set_warnings(feature_cache_helper)
woc_add_test(toolkit/feature_cache_test SOURCES toolkit/feature_cache_test.cc
             LIBS woc::toolkit hdf5::hdf5)
target_compile_definitions(toolkit_feature_cache_test PRIVATE
  "WOC_FEATURE_CACHE_HELPER=\"$<TARGET_FILE:feature_cache_helper>\"")
add_dependencies(toolkit_feature_cache_test feature_cache_helper)
woc_add_test(toolkit/system_info_test SOURCES toolkit/system_info_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/model_check_test SOURCES toolkit/model_check_test.cc
             LIBS woc::toolkit woc_test_networks)
woc_add_test(toolkit/model_fetch_test SOURCES toolkit/model_fetch_test.cc
             LIBS woc::toolkit woc_test_http)
woc_add_test(toolkit/image_check_test SOURCES toolkit/image_check_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/perceptual_hash_test SOURCES toolkit/perceptual_hash_test.cc
             LIBS woc::toolkit)
woc_add_test(toolkit/hamming_index_test SOURCES toolkit/hamming_index_test.cc LIBS woc::toolkit)
woc_add_test(toolkit/http_download_test SOURCES toolkit/http_download_test.cc
             LIBS woc::toolkit woc_test_http)
woc_add_test(toolkit/fetch_test SOURCES toolkit/fetch_test.cc LIBS woc::toolkit woc_test_http)
woc_add_test(toolkit/dataset_build_test SOURCES toolkit/dataset_build_test.cc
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
woc_add_test(apps/train_eval_export_test SOURCES apps/train_eval_export_test.cc LIBS woc::toolkit)
woc_add_test(apps/detect_command_test SOURCES apps/detect_command_test.cc
             LIBS woc::toolkit woc_test_networks)
woc_add_test(apps/track_command_test SOURCES apps/track_command_test.cc LIBS woc::toolkit)
woc_add_test(apps/demo_reproduce_command_test SOURCES apps/demo_reproduce_command_test.cc
             LIBS woc::toolkit)
woc_add_test(apps/non_utf8_paths_test SOURCES apps/non_utf8_paths_test.cc LIBS woc::toolkit)
woc_add_test(apps/hostile_input_test SOURCES apps/hostile_input_test.cc LIBS woc::toolkit)

if(WOC_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
