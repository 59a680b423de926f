# The yk6d CLI: only wiring; every subcommand calls into the libraries.
add_executable(yk6d main.cpp cmd_info.cpp cmd_render.cpp cmd_bench.cpp cmd_generate.cpp cmd_check_labels.cpp cmd_eval.cpp cmd_train.cpp cmd_predict.cpp cmd_export.cpp cmd_bench_infer.cpp cmd_bench_train.cpp cmd_bench_predict.cpp cmd_launch.cpp cmd_board.cpp cmd_calibrate.cpp cmd_annotate.cpp scene_util.cpp)
target_link_libraries(yk6d PRIVATE yk6d_calib yk6d_trainer yk6d_eval yk6d_generator yk6d_model yk6d_geometry yk6d_renderer yk6d_viz opencv_imgcodecs opencv_imgproc opencv_videoio CLI11::CLI11 nlohmann_json::nlohmann_json yk6d_warnings)
target_include_directories(yk6d PRIVATE ${PROJECT_BINARY_DIR}/generated)  # yk6d_version.hpp
install(TARGETS yk6d RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/assets/ DESTINATION ${CMAKE_INSTALL_DATADIR}/yk6d/assets)
