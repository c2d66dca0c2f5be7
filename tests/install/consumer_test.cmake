# Installs the woc runtime from BUILD_DIR into a scratch prefix, configures and builds the
# consumer project against it (a C++17 project that also compiles every installed public header),
# runs the consumer and checks what it prints.
file(REMOVE_RECURSE "${WORK_DIR}")
set(prefix "${WORK_DIR}/prefix")

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE result OUTPUT_VARIABLE output ERROR_VARIABLE output)
  if(NOT result EQUAL 0)
    message(FATAL_ERROR "command failed (${result}): ${ARGN}\n${output}")
  endif()
  set(last_output "${output}" PARENT_SCOPE)
endfunction()

run("${CMAKE_COMMAND}" --install "${BUILD_DIR}" --prefix "${prefix}" --component runtime)
if(NOT EXISTS "${prefix}/include/woc/runtime/base/error.h")
  message(FATAL_ERROR "the runtime headers were not installed")
endif()
file(GLOB toolkit_files "${prefix}/include/woc/toolkit/*")
if(toolkit_files)
  message(FATAL_ERROR "offline toolkit headers must not be installed: ${toolkit_files}")
endif()

# A sanitized runtime needs a sanitized consumer: the ASan runtime must be loaded first.
set(consumer_flags "")
if(SANITIZE)
  set(consumer_flags "-DCMAKE_CXX_FLAGS=-fsanitize=address,undefined")
endif()
run("${CMAKE_COMMAND}" -S "${CONSUMER_DIR}" -B "${WORK_DIR}/build" -G "${GENERATOR}"
    "-DCMAKE_PREFIX_PATH=${prefix}" ${consumer_flags})
run("${CMAKE_COMMAND}" --build "${WORK_DIR}/build")

# The runtime must not link anything from the toolkit's world. Only its own NEEDED entries are
# checked: Debian's OpenCV itself pulls in GDAL, and through it libcurl and HDF5, which woc
# cannot change.
file(GLOB runtime_libraries "${prefix}/lib/libwoc_runtime.so*")
list(GET runtime_libraries 0 runtime_library)
find_program(READELF readelf REQUIRED)
run("${READELF}" -d "${runtime_library}")
string(REGEX MATCHALL "\\(NEEDED\\)[^\n]*" needed "${last_output}")
if(NOT needed MATCHES "libopencv_core")
  message(FATAL_ERROR "could not read the runtime's dependencies: ${last_output}")
endif()
# The second feature engine: a truck needs Debian's libdnnl2.6 (no headers, privately linked).
if(NOT needed MATCHES "libdnnl")
  message(FATAL_ERROR "the runtime does not link oneDNN: ${needed}")
endif()
foreach(entry IN LISTS needed)
  if(entry MATCHES "hdf5|libsvm|libcurl|pugixml")
    message(FATAL_ERROR "the vehicle runtime links a training-only library: ${entry}")
  endif()
endforeach()

set(ENV{LD_LIBRARY_PATH} "${prefix}/lib:$ENV{LD_LIBRARY_PATH}")
run("${WORK_DIR}/build/consumer")
if(NOT last_output MATCHES "frame.png: expected a depth frame, found nothing")
  message(FATAL_ERROR "unexpected consumer output: ${last_output}")
endif()
message(STATUS "consumer built and ran against ${prefix}: ${last_output}")
