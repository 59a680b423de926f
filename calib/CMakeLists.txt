# calib: printed boards (chessboard, ChArUco), their detection, camera calibration (OpenCV's calib3d and aruco),
# and annotation of a user's photos (board pose x object-on-board, labelled by the generator, written as BOP).
add_library(yk6d_calib STATIC src/board.cpp src/calibrate.cpp src/annotate.cpp)
target_include_directories(yk6d_calib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(yk6d_calib PUBLIC yk6d_core yk6d_geometry yk6d_model opencv_core
                      PRIVATE yk6d_generator yk6d_renderer yk6d_viz opencv_aruco opencv_calib3d opencv_imgproc opencv_imgcodecs opencv_videoio
                              yaml-cpp nlohmann_json::nlohmann_json ZLIB::ZLIB yk6d_warnings)
