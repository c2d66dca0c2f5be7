# The configure-time oneDNN version check (cmake/WocOneDnnVersion.cmake) on fake headers: 2.x
# passes and reports its version; 3.x, 1.x and a header without a version stop with a message
# naming the found and the needed version.
#   cmake -DMODULE_DIR=<repo>/cmake -DWORK_DIR=<scratch> -P onednn_version_test.cmake
if(DEFINED INCLUDE_DIR)  # One check, run as a child so that its FATAL_ERROR can be observed.
  list(APPEND CMAKE_MODULE_PATH "${MODULE_DIR}")
  include(WocOneDnnVersion)
  woc_check_onednn_version("${INCLUDE_DIR}")
  message(STATUS "accepted ${WOC_DNNL_VERSION}")
  return()
endif()

function(write_header dir major minor patch)
  set(text "")
  if(NOT major STREQUAL "")
    string(APPEND text "#define DNNL_VERSION_MAJOR ${major}\n#define DNNL_VERSION_MINOR ${minor}\n"
                       "#define DNNL_VERSION_PATCH ${patch}\n#define DNNL_VERSION_HASH  \"N/A\"\n")
  endif()
  file(WRITE "${dir}/oneapi/dnnl/dnnl_version.h" "${text}")
endfunction()

# Runs the check on a header of major.minor.patch; fails the test unless it succeeds as
# `should_pass` says and its output contains `expected`.
function(expect major minor patch should_pass expected)
  set(dir "${WORK_DIR}/onednn-${major}.${minor}.${patch}")
  file(REMOVE_RECURSE "${dir}")
  write_header("${dir}" "${major}" "${minor}" "${patch}")
  execute_process(COMMAND "${CMAKE_COMMAND}" -DMODULE_DIR=${MODULE_DIR} -DINCLUDE_DIR=${dir}
                          -P "${CMAKE_CURRENT_LIST_FILE}"
                  RESULT_VARIABLE result OUTPUT_VARIABLE out ERROR_VARIABLE err)
  set(output "${out}${err}")
  string(REGEX REPLACE "[ \n]+" " " output "${output}")  # CMake wraps long messages.
  if(should_pass AND NOT result EQUAL 0)
    message(FATAL_ERROR "oneDNN ${major}.${minor}.${patch} was refused: ${output}")
  elseif(NOT should_pass AND result EQUAL 0)
    message(FATAL_ERROR "oneDNN ${major}.${minor}.${patch} was accepted: ${output}")
  endif()
  string(FIND "${output}" "${expected}" at)
  if(at EQUAL -1)
    message(FATAL_ERROR "expected \"${expected}\" in the output for oneDNN "
                        "${major}.${minor}.${patch}: ${output}")
  endif()
endfunction()

expect(2 6 3 TRUE "accepted 2.6.3")
expect(3 0 0 FALSE "oneDNN 3.0.0 found")
expect(3 4 1 FALSE "woc needs oneDNN 2.x (>= 2.0, < 3.0)")
expect(1 8 0 FALSE "oneDNN 1.8.0 found")
expect("" "" "" FALSE "has no DNNL_VERSION_MAJOR")
