add_library(yk6d_core INTERFACE)
target_include_directories(yk6d_core INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(yk6d_core INTERFACE nlohmann_json::nlohmann_json)

# The settings engine (config_fields.hpp): header-only, on yaml-cpp; for the rooms that read key: value settings.
add_library(yk6d_config INTERFACE)
target_link_libraries(yk6d_config INTERFACE yk6d_core yaml-cpp)
