# Small helpers shared by the project's CMake files.

# Warnings for the project's own code only; third-party headers come in as SYSTEM includes.
# GCC 12 at -O2/-O3 reports -Wrestrict on "literal" + std::string inside libstdc++ (GCC bug
# 105329), a false positive that points at our call sites; it is switched off for GCC only.
function(woc_set_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic
                                           $<$<CXX_COMPILER_ID:GNU>:-Wno-restrict>)
endfunction()

# woc_add_test(<area>/<name> SOURCES ... [LIBS ...] [LABELS ...])
# Adds a GoogleTest executable whose ctest name reads like "runtime/camera_test". Each test
# process gets WOC_SOURCE_DIR, WOC_SHARED_DIR and WOC_BINARY (the woc executable; unset in a
# runtime-only build, which has none) in its environment so tests can find shipped files,
# ../shared and the command under test, and a short OpenMP spin (see apps/woc/main.cc): ctest
# runs tests side by side on few cores.
function(woc_add_test name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  string(REPLACE "/" "_" target "${name}")
  add_executable(${target} ${ARG_SOURCES})
  target_link_libraries(${target} PRIVATE ${ARG_LIBS} woc_test_support GTest::gtest GTest::gtest_main)
  woc_set_warnings(${target})
  add_test(NAME ${name} COMMAND ${target})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 600)
  endif()
  set(environment
      "WOC_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
      "WOC_SHARED_DIR=${PROJECT_SOURCE_DIR}/../shared"
      "GOMP_SPINCOUNT=10000")
  if(TARGET woc)
    list(APPEND environment "WOC_BINARY=$<TARGET_FILE:woc>")
  endif()
  set_tests_properties(${name} PROPERTIES
    TIMEOUT ${ARG_TIMEOUT}
    LABELS "${ARG_LABELS}"
    ENVIRONMENT "${environment}")
endfunction()
