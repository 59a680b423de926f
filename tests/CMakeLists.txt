find_package(GTest REQUIRED)
include(GoogleTest)

# One executable per area; gtest_discover_tests registers each TEST with ctest.
function(yk6d_add_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE GTest::gtest GTest::gtest_main yk6d_warnings)
  target_compile_definitions(${name} PRIVATE YK6D_ASSETS_DIR="${PROJECT_SOURCE_DIR}/assets"
                                             YK6D_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
  # Label "unit": the suite the sanitizer build runs (scripts/setup.sh --sanitize); the CLI scripts are "cli".
  gtest_discover_tests(${name} TEST_PREFIX "${name}." DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 900 LABELS unit)
endfunction()

yk6d_add_test(test_geometry test_geometry.cpp)
target_link_libraries(test_geometry PRIVATE yk6d_geometry opencv_core opencv_calib3d opencv_imgproc)

yk6d_add_test(test_model test_model.cpp)
target_link_libraries(test_model PRIVATE yk6d_model nlohmann_json::nlohmann_json opencv_core opencv_imgcodecs)

# CLI behaviour: help, `info --json` keys and values, exit code 2 and a one-line error on bad input.
add_test(NAME cli_help COMMAND yk6d --help)
add_test(NAME arch_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/arch_test.sh ${PROJECT_SOURCE_DIR})
add_test(NAME cli_info_bundled COMMAND yk6d info woodToy --json)
add_test(NAME cli_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh $<TARGET_FILE:yk6d>)

yk6d_add_test(test_renderer test_renderer.cpp)
target_link_libraries(test_renderer PRIVATE yk6d_renderer yk6d_model yk6d_geometry nanoflann::nanoflann)
# The renderer's private headers: device_selector.hpp is unit-tested without Vulkan.
target_include_directories(test_renderer PRIVATE ${PROJECT_SOURCE_DIR}/renderer/src)

# BOP reader and check-labels on small datasets the test writes itself (renders on lavapipe).
yk6d_add_test(test_bop test_bop.cpp)
target_link_libraries(test_bop PRIVATE yk6d_generator yk6d_renderer yk6d_model yk6d_geometry opencv_core opencv_imgproc
                                       opencv_imgcodecs nlohmann_json::nlohmann_json)
# CheckLabelsCli runs this binary (exit codes 0 / 1 / 2); it skips itself while check-labels is not wired in.
target_compile_definitions(test_bop PRIVATE YK6D_CLI="$<TARGET_FILE:yk6d>")
add_dependencies(test_bop yk6d)

yk6d_add_test(test_generator test_generator.cpp)
target_link_libraries(test_generator PRIVATE yk6d_generator nlohmann_json::nlohmann_json opencv_imgcodecs opencv_imgproc)
target_compile_definitions(test_generator PRIVATE YK6D_BINARY="$<TARGET_FILE:yk6d>")
add_dependencies(test_generator yk6d)
add_test(NAME cli_generate_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_generate_test.sh $<TARGET_FILE:yk6d>)
# deploy/slurm/generate.sbatch on a real one-node Slurm (scripts/test-slurm.sh); skipped where Debian's slurm-wlm
# and munge are not installed or this is not root (slurmd launches the tasks).
add_test(NAME slurm_generate_test
         COMMAND bash -c "for c in munged slurmctld slurmd sbatch sinfo squeue scancel scontrol ss; do command -v $c >/dev/null || exit 77; done; [ \"$(id -u)\" = 0 ] || exit 77; exec \"$0\"/scripts/test-slurm.sh"
                 ${PROJECT_SOURCE_DIR})
set_tests_properties(slurm_generate_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900 ENVIRONMENT "YK6D=$<TARGET_FILE:yk6d>")

yk6d_add_test(test_eval test_eval.cpp)
target_link_libraries(test_eval PRIVATE yk6d_eval yk6d_model nlohmann_json::nlohmann_json)
target_compile_definitions(test_eval PRIVATE YK6D_BINARY="$<TARGET_FILE:yk6d>")
add_dependencies(test_eval yk6d)

# viz/plot: the results.png chart grid and its CSV reader.
yk6d_add_test(test_viz_plot test_viz_plot.cpp)
target_link_libraries(test_viz_plot PRIVATE yk6d_viz opencv_core)

# trainer: SVD head, geodesic loss, assignment, decoding, network counts, resume, overfit, bad input (LibTorch).
yk6d_add_test(test_trainer test_trainer.cpp)
target_link_libraries(test_trainer PRIVATE yk6d_trainer yk6d_geometry nlohmann_json::nlohmann_json)
# Data-parallel training: scheduler variables, ranks' shares of the draws, and 2 Gloo ranks (yk6d launch) against
# one rank with the whole batch.
yk6d_add_test(test_distributed test_distributed.cpp)
target_link_libraries(test_distributed PRIVATE yk6d_trainer opencv_core)
target_compile_definitions(test_distributed PRIVATE YK6D_BINARY="$<TARGET_FILE:yk6d>")
add_dependencies(test_distributed yk6d)
add_test(NAME cli_launch_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_launch_test.sh $<TARGET_FILE:yk6d>)
set_tests_properties(cli_launch_test PROPERTIES TIMEOUT 600 SKIP_RETURN_CODE 77)
add_test(NAME cli_train_test COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_train_test.sh $<TARGET_FILE:yk6d>)
set_tests_properties(cli_train_test PROPERTIES TIMEOUT 600)

# Deployment: the embedding API (libyk6d.so, yk6d/yk6d.hpp) against the CLI's predict, videos in predict, and the
# installed package used from a standalone project (examples/estimate_pose).
yk6d_add_test(test_deploy test_deploy.cpp)
target_link_libraries(test_deploy PRIVATE yk6d::yk6d yk6d_core opencv_imgcodecs opencv_imgproc opencv_videoio nlohmann_json::nlohmann_json)
target_compile_definitions(test_deploy PRIVATE YK6D_BINARY="$<TARGET_FILE:yk6d>")
add_dependencies(test_deploy yk6d)
add_test(NAME install_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} $<TARGET_FILE:yk6d>)
set_tests_properties(install_test PROPERTIES TIMEOUT 600)

# calib: boards, their detection, calibration on boards rendered by the renderer and distorted (issue 43).
yk6d_add_test(test_calib test_calib.cpp)
target_link_libraries(test_calib PRIVATE yk6d_calib yk6d_generator yk6d_renderer yk6d_model yk6d_geometry opencv_core opencv_calib3d opencv_imgproc opencv_imgcodecs opencv_videoio)
# The annotated split trains: the test runs `yk6d train data=bop:...` on it.
target_compile_definitions(test_calib PRIVATE YK6D_BINARY="$<TARGET_FILE:yk6d>")
add_dependencies(test_calib yk6d)
# Not a test: the photos of the annotate experiments (scripts/experiments/annotate_weights.sh), from the same scenes.
add_executable(yk6d_board_shots tools/board_shots.cpp)
target_include_directories(yk6d_board_shots PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(yk6d_board_shots PRIVATE yk6d_calib yk6d_renderer yk6d_model yk6d_geometry CLI11::CLI11 opencv_core opencv_calib3d opencv_imgproc opencv_imgcodecs yk6d_warnings)
target_compile_definitions(yk6d_board_shots PRIVATE YK6D_ASSETS_DIR="${PROJECT_SOURCE_DIR}/assets")
