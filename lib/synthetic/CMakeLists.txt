# woc::synthetic: the ray-cast box world that renders RGB-D frames with exact labels. `woc synth`
# builds its warehouses on it and the segmentation and pipeline tests render their frames with it.
# It needs only woc::runtime (cameras and boxes), so a runtime-only build can still test the
# runtime's depth stages on rendered frames. Static and never installed: no truck links it.

add_library(woc_synthetic STATIC src/synthetic_scene.cc)
add_library(woc::synthetic ALIAS woc_synthetic)
target_include_directories(woc_synthetic PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_link_libraries(woc_synthetic PUBLIC woc::runtime)
woc_set_warnings(woc_synthetic)
