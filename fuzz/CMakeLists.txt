# Fuzz targets, one per parser a user's file reaches. With YK6D_FUZZ (clang) each links libFuzzer and searches
# (scripts/fuzz.sh); otherwise each is a replayer that runs the files it is given once, so the seeds in seeds/
# and the regression inputs in tests/data/fuzz/ run in ctest with any compiler (and under the sanitizers).
set(yk6d_fuzz_targets generator_config train_config model_yaml bop_json results_csv camera_spec obj_model)
set(yk6d_fuzz_libs_generator_config yk6d_generator)
set(yk6d_fuzz_libs_train_config yk6d_trainer)
set(yk6d_fuzz_libs_model_yaml yk6d_trainer)
set(yk6d_fuzz_libs_bop_json yk6d_generator)
set(yk6d_fuzz_libs_results_csv yk6d_eval)
set(yk6d_fuzz_libs_camera_spec yk6d_generator)
set(yk6d_fuzz_libs_obj_model yk6d_model)
set(yk6d_fuzz_repo_seeds_generator_config ${PROJECT_SOURCE_DIR}/configs/generate.yaml ${PROJECT_SOURCE_DIR}/configs/demo/generate.yaml)
set(yk6d_fuzz_repo_seeds_train_config ${PROJECT_SOURCE_DIR}/configs/train.yaml ${PROJECT_SOURCE_DIR}/configs/demo/train.yaml)
set(yk6d_fuzz_repo_seeds_model_yaml ${PROJECT_SOURCE_DIR}/configs/models/yk6d11.yaml)
set(YK6D_FUZZ_SMOKE_MUTANTS 300 CACHE STRING "Seeded mutants of each input that the fuzz_replay_* tests run")

foreach(t ${yk6d_fuzz_targets})
  if(YK6D_FUZZ)
    add_executable(fuzz_${t} fuzz_${t}.cpp)
    target_link_options(fuzz_${t} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(fuzz_${t} fuzz_${t}.cpp replay_main.cpp)
  endif()
  target_link_libraries(fuzz_${t} PRIVATE ${yk6d_fuzz_libs_${t}} yk6d_core yk6d_warnings)
  if(NOT YK6D_FUZZ AND YK6D_BUILD_TESTS)
    # The seeds, the repo's own files of that kind, every crasher found so far, and a few hundred seeded mutants
    # of each (a search of a few seconds that needs no clang: fuzz/replay_main.cpp).
    add_test(NAME fuzz_replay_${t} COMMAND fuzz_${t} --mutate ${YK6D_FUZZ_SMOKE_MUTANTS} ${CMAKE_CURRENT_SOURCE_DIR}/seeds/${t}
                                           ${yk6d_fuzz_repo_seeds_${t}} ${PROJECT_SOURCE_DIR}/tests/data/fuzz/${t})
    set_tests_properties(fuzz_replay_${t} PROPERTIES LABELS "unit;fuzz" TIMEOUT 300)
  endif()
endforeach()
add_custom_target(fuzz_targets)
foreach(t ${yk6d_fuzz_targets})
  add_dependencies(fuzz_targets fuzz_${t})
endforeach()
