# renderer: off-screen Vulkan (lavapipe on CPU, any GPU driver). Knows meshes and cameras, no datasets.
# renderer.cpp: Impl glue and the public API; the other files by role (see the top of renderer.cpp).
add_library(yk6d_renderer STATIC
  src/renderer.cpp src/device.cpp src/device_selector.cpp src/resources.cpp src/pipeline.cpp src/frame_recorder.cpp
  src/projection.cpp)
target_include_directories(yk6d_renderer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(yk6d_renderer
  PUBLIC yk6d_core yk6d_geometry yk6d_model
  PRIVATE Vulkan::Vulkan yk6d_shaders opencv_core opencv_imgproc yk6d_warnings)
