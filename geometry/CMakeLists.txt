# geometry: the pose maths. Depends on Eigen and nanoflann only (nothing else of ours).
add_library(yk6d_geometry STATIC src/camera.cpp src/pose.cpp src/metrics.cpp src/box_depth.cpp)
target_include_directories(yk6d_geometry PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(yk6d_geometry PUBLIC Eigen3::Eigen PRIVATE nanoflann::nanoflann yk6d_warnings)
