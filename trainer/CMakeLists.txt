# trainer: evaluation (this library needs no LibTorch, so `yk6d eval --results` works on any machine).
add_library(yk6d_eval STATIC src/evaluate.cpp)
target_include_directories(yk6d_eval PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(yk6d_eval PUBLIC yk6d_core yk6d_geometry PRIVATE yk6d_generator yk6d_model nlohmann_json::nlohmann_json yk6d_warnings)
