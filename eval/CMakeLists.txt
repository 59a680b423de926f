# eval: scoring pose estimates on BOP splits (ADD(-S), 2D projection, 5 cm 5 deg, AR_MSSD/MSPD, false positives,
# score calibration, BOP results CSV), and render-and-compare verification of poses (verify.hpp). No LibTorch:
# `yk6d eval --results` scores any method's CSV anywhere.
add_library(yk6d_eval STATIC src/evaluate.cpp src/verify.cpp)
target_include_directories(yk6d_eval PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(yk6d_eval PUBLIC yk6d_core yk6d_geometry yk6d_model yk6d_generator opencv_core PRIVATE yk6d_renderer opencv_imgproc opencv_imgcodecs nlohmann_json::nlohmann_json yk6d_warnings)
