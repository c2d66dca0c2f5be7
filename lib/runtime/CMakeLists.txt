# woc::runtime: what a vehicle links. Depends only on OpenCV, oneDNN, Eigen, nlohmann-json and
# the header-only nanoflann; never on HDF5, libsvm or libcurl.

set(WOC_BUILD_INFO_CC "${CMAKE_CURRENT_BINARY_DIR}/generated/build_info.cc")
add_custom_target(woc_build_info
  COMMAND "${CMAKE_COMMAND}"
          -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
          -DINPUT=${CMAKE_CURRENT_SOURCE_DIR}/src/base/build_info.cc.in
          -DOUTPUT=${WOC_BUILD_INFO_CC}
          -DWOC_VERSION=${PROJECT_VERSION}
          -DWOC_BUILD_TYPE=${CMAKE_BUILD_TYPE}
          "-DWOC_COMPILER=${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}"
          -P "${PROJECT_SOURCE_DIR}/cmake/GenerateBuildInfo.cmake"
  BYPRODUCTS "${WOC_BUILD_INFO_CC}"
  COMMENT "Recording the woc version and commit"
  VERBATIM)

add_library(woc_runtime SHARED
  # base/: errors, logging, safe input, names, hashing, threads, build facts
  src/base/error.cc
  src/base/file_reading.cc
  src/base/json_input.cc
  src/base/log.cc
  src/base/names.cc
  src/base/sha256.cc
  src/base/threading.cc
  # geometry/: the camera, the floor plane, boxes into the image
  src/geometry/camera.cc
  src/geometry/footprint.cc
  src/geometry/ground_plane.cc
  src/geometry/roi.cc
  # perception/: obstacles from depth, plausible sizes, the per-frame pipeline, tracks
  src/perception/depth_segmentation.cc
  src/perception/floor_tracking.cc
  src/perception/pipeline.cc
  src/perception/size_filter.cc
  src/perception/tracker.cc
  # features/: model descriptions, CNN / HOG feature extractors and their engines
  src/features/dnn_feature_extractor.cc
  src/features/feature_extractor.cc
  src/features/feature_extractor_factory.cc
  src/features/feature_pooling.cc
  src/features/hog_feature_extractor.cc
  src/features/int8_calibration.cc
  src/features/model_description.cc
  src/features/onednn_network.cc
  # classification/: linear SVMs, the classifier, model bundles, the bundle-driven step
  src/classification/bundle_obstacle_classifier.cc
  src/classification/bundle_pipeline.cc
  src/classification/classifier.cc
  src/classification/linear_classifier.cc
  src/classification/model_bundle.cc
  # internal/: support shared with the toolkit; never installed
  src/internal/assignment.cc
  src/internal/json_object_reader.cc
  src/internal/parallel.cc
  src/internal/stopwatch.cc
  # what describes the whole runtime
  src/system_info.cc
  "${WOC_BUILD_INFO_CC}"
)
add_library(woc::runtime ALIAS woc_runtime)
add_dependencies(woc_runtime woc_build_info)
set_target_properties(woc_runtime PROPERTIES
  EXPORT_NAME runtime
  OUTPUT_NAME woc_runtime
  VERSION ${PROJECT_VERSION}
  SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
# internal/ holds support code shared by the runtime and the toolkit (woc/internal/*.h). It is on
# the include path in the build tree only and is never installed: it is not part of the API.
target_include_directories(woc_runtime PUBLIC
  "$<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>"
  "$<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/internal>"
  "$<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>")
target_compile_features(woc_runtime PUBLIC cxx_std_17)
target_link_libraries(woc_runtime
  PUBLIC opencv_core opencv_imgproc opencv_imgcodecs opencv_dnn opencv_objdetect opencv_calib3d
         Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE nanoflann::nanoflann "${WOC_DNNL_LIBRARY}" "${WOC_GOMP_LIBRARY}")
target_include_directories(woc_runtime SYSTEM PRIVATE "${WOC_DNNL_INCLUDE_DIR}")
# Private headers of a room (perception/depth_segmentation_phases.h) are named from src/.
target_include_directories(woc_runtime PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/src")
woc_set_warnings(woc_runtime)
# Where the model descriptions woc ships are found (model_description.h, ShippedModelFolder):
# the source tree's models/ for the library in this build tree, share/woc/models beside an
# installed one. On this one file only, so that changing them recompiles nothing else.
file(RELATIVE_PATH WOC_MODELS_FROM_LIBRARY_DIR "${CMAKE_INSTALL_FULL_LIBDIR}"
     "${CMAKE_INSTALL_FULL_DATADIR}/woc/models")
set_source_files_properties(src/features/model_description.cc PROPERTIES COMPILE_DEFINITIONS
  "WOC_BUILD_LIBRARY_DIR=\"${CMAKE_CURRENT_BINARY_DIR}\";WOC_SOURCE_MODELS_DIR=\"${PROJECT_SOURCE_DIR}/models\";WOC_MODELS_FROM_LIBRARY_DIR=\"${WOC_MODELS_FROM_LIBRARY_DIR}\"")
target_link_libraries(woc_runtime PRIVATE ${CMAKE_DL_LIBS})

install(TARGETS woc_runtime EXPORT wocTargets
  LIBRARY DESTINATION "${CMAKE_INSTALL_LIBDIR}" COMPONENT runtime
  ARCHIVE DESTINATION "${CMAKE_INSTALL_LIBDIR}" COMPONENT runtime
  RUNTIME DESTINATION "${CMAKE_INSTALL_BINDIR}" COMPONENT runtime)
install(DIRECTORY include/woc DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}" COMPONENT runtime)
# The model descriptions (and the configs they ship), where ShippedModelFolder() looks.
install(DIRECTORY "${PROJECT_SOURCE_DIR}/models/" DESTINATION "${CMAKE_INSTALL_DATADIR}/woc/models"
        COMPONENT runtime FILES_MATCHING PATTERN "*.json" PATTERN "*.prototxt")
