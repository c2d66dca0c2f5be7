# libFuzzer targets for every parser. Built only with clang and WOC_BUILD_FUZZERS=ON
# (scripts/fuzz.sh does both); the same entry points run under ctest in
# toolkit/parser_property_test with random mutations.
add_library(woc_fuzz_entries STATIC parser_fuzz_entries.cc)
target_include_directories(woc_fuzz_entries PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}")
target_link_libraries(woc_fuzz_entries PUBLIC woc::toolkit)
foreach(name manifest inria voc bing dataset_index csv model_description calibration labels
             recording_lists size_table model_bundle rejects url_map image_header)
  add_executable(${name}_fuzzer ${name}_fuzzer.cc)
  target_link_libraries(${name}_fuzzer PRIVATE woc_fuzz_entries)
  target_compile_options(${name}_fuzzer PRIVATE -fsanitize=fuzzer)
  target_link_options(${name}_fuzzer PRIVATE -fsanitize=fuzzer)
endforeach()
