# woc::runtime: what a vehicle links. Depends only on OpenCV, oneDNN, Eigen, nlohmann-json and
# the header-only nanoflann; never on HDF5, libsvm or libcurl.

set(WOC_BUILD_INFO_CC "${CMAKE_CURRENT_BINARY_DIR}/generated/build_info.cc")
add_custom_target(woc_build_info
  COMMAND "${CMAKE_COMMAND}"
          -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
          -DINPUT=${CMAKE_CURRENT_SOURCE_DIR}/src/build_info.cc.in
          -DOUTPUT=${WOC_BUILD_INFO_CC}
          -DWOC_VERSION=${PROJECT_VERSION}
          -DWOC_BUILD_TYPE=${CMAKE_BUILD_TYPE}
          "-DWOC_COMPILER=${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}"
          -P "${PROJECT_SOURCE_DIR}/cmake/GenerateBuildInfo.cmake"
  BYPRODUCTS "${WOC_BUILD_INFO_CC}"
  COMMENT "Recording the woc version and commit"
  VERBATIM)

add_library(woc_runtime SHARED
  src/bundle_obstacle_classifier.cc
  src/camera.cc
  src/depth_segmentation.cc
  src/error.cc
  src/ground_plane.cc
  src/pipeline.cc
  src/roi.cc
  src/feature_extractor.cc
  src/file_reading.cc
  src/dnn_feature_extractor.cc
  src/feature_extractor_factory.cc
  src/feature_pooling.cc
  src/hog_feature_extractor.cc
  src/internal/assignment.cc
  src/internal/json_object_reader.cc
  src/internal/parallel.cc
  src/internal/stopwatch.cc
  src/json_input.cc
  src/model_description.cc
  src/classifier.cc
  src/linear_classifier.cc
  src/log.cc
  src/model_bundle.cc
  src/names.cc
  src/int8_calibration.cc
  src/onednn_network.cc
  src/sha256.cc
  src/size_filter.cc
  src/system_info.cc
  src/threading.cc
  src/tracker.cc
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
woc_set_warnings(woc_runtime)

install(TARGETS woc_runtime EXPORT wocTargets
  LIBRARY DESTINATION "${CMAKE_INSTALL_LIBDIR}" COMPONENT runtime
  ARCHIVE DESTINATION "${CMAKE_INSTALL_LIBDIR}" COMPONENT runtime
  RUNTIME DESTINATION "${CMAKE_INSTALL_BINDIR}" COMPONENT runtime)
install(DIRECTORY include/woc DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}" COMPONENT runtime)
