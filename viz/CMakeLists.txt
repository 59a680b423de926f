# viz: overlays and visualisations (OpenCV drawing on top of geometry/), and opening videos to show them on.
add_library(yk6d_viz STATIC src/overlay.cpp src/plot.cpp src/video.cpp)
target_include_directories(yk6d_viz PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(yk6d_viz PUBLIC yk6d_geometry opencv_core opencv_videoio PRIVATE yk6d_core opencv_imgproc yk6d_warnings)
