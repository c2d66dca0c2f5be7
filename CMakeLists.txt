cmake_minimum_required(VERSION 3.22)
project(woc VERSION 0.1.0 DESCRIPTION "Warehouse obstacle classification" LANGUAGES C CXX)

# The runtime is what a vehicle links; the toolkit and the woc command are offline tools that
# pull in HDF5, libsvm and libcurl. A vehicle build can switch the offline part off.
option(WOC_BUILD_TOOLKIT "Build the offline toolkit and the woc command" ON)
option(WOC_BUILD_TESTS "Build the tests" ON)
option(WOC_BUILD_BENCHMARKS "Build the benchmarks (needs Google Benchmark)" ON)
option(WOC_BUILD_FUZZERS "Build the libFuzzer targets (clang only)" OFF)
option(WOC_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(WOC_TSAN "Build with ThreadSanitizer (sh scripts/test.sh --tsan)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

list(APPEND CMAKE_MODULE_PATH "${PROJECT_SOURCE_DIR}/cmake")
include(GNUInstallDirs)
include(WocHelpers)

if(WOC_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(WOC_TSAN)
  if(WOC_SANITIZE)
    message(FATAL_ERROR "WOC_TSAN and WOC_SANITIZE exclude each other (ThreadSanitizer cannot run "
                        "beside AddressSanitizer): use two build folders")
  endif()
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
endif()

# Runtime dependencies: all a vehicle needs.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs dnn objdetect calib3d)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(nanoflann REQUIRED)
# oneDNN, the second feature engine (Debian libdnnl-dev; a truck needs only libdnnl2.6). Found by
# hand rather than through its CMake package, which also asks for OpenCL headers that woc does
# not use. Debian builds it on GNU OpenMP, whose thread count the engine sets per call.
find_path(WOC_DNNL_INCLUDE_DIR oneapi/dnnl/dnnl.hpp)
find_library(WOC_DNNL_LIBRARY NAMES dnnl)
find_library(WOC_GOMP_LIBRARY NAMES gomp libgomp.so.1)
if(NOT WOC_DNNL_INCLUDE_DIR OR NOT WOC_DNNL_LIBRARY OR NOT WOC_GOMP_LIBRARY)
  message(FATAL_ERROR "oneDNN not found (oneapi/dnnl/dnnl.hpp, libdnnl, libgomp): "
                      "sh scripts/setup.sh --no-build installs libdnnl-dev")
endif()
include(WocOneDnnVersion)
woc_check_onednn_version("${WOC_DNNL_INCLUDE_DIR}")
message(STATUS "Found oneDNN ${WOC_DNNL_VERSION}: ${WOC_DNNL_LIBRARY}")

if(WOC_BUILD_TOOLKIT)
  find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs dnn objdetect calib3d ml videoio)
  find_package(HDF5 1.10 REQUIRED COMPONENTS C CXX)
  find_package(LIBSVM 3 REQUIRED)
  find_package(CURL REQUIRED)
  find_package(CLI11 2 REQUIRED)
  find_package(pugixml REQUIRED)
endif()

add_subdirectory(lib/runtime)
# Rendered RGB-D frames: for `woc synth` and for the tests of the runtime's depth stages.
if(WOC_BUILD_TOOLKIT OR WOC_BUILD_TESTS)
  add_subdirectory(lib/synthetic)
endif()
if(WOC_BUILD_TOOLKIT)
  add_subdirectory(lib/toolkit)
  add_subdirectory(apps/woc)
endif()

# Without the toolkit only the runtime's own tests are built (tests/CMakeLists.txt).
if(WOC_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()

if(WOC_BUILD_BENCHMARKS AND WOC_BUILD_TOOLKIT)
  find_package(benchmark REQUIRED)
  add_subdirectory(benchmarks)
endif()

# Package the runtime so a vehicle project can find_package(woc) and link woc::runtime.
include(CMakePackageConfigHelpers)
install(EXPORT wocTargets NAMESPACE woc:: DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/woc"
        COMPONENT runtime)
configure_package_config_file(cmake/wocConfig.cmake.in "${PROJECT_BINARY_DIR}/wocConfig.cmake"
                              INSTALL_DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/woc")
write_basic_package_version_file("${PROJECT_BINARY_DIR}/wocConfigVersion.cmake"
                                 COMPATIBILITY SameMinorVersion)
install(FILES "${PROJECT_BINARY_DIR}/wocConfig.cmake" "${PROJECT_BINARY_DIR}/wocConfigVersion.cmake"
        DESTINATION "${CMAKE_INSTALL_LIBDIR}/cmake/woc" COMPONENT runtime)
