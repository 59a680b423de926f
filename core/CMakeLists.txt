add_library(yk6d_core INTERFACE)
target_include_directories(yk6d_core INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(yk6d_core INTERFACE nlohmann_json::nlohmann_json)
