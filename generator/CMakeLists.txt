# generator: scene sampling, rendering, labels, augmentation, BOP files and the in-memory stream.
# Knows no network (no LibTorch here).
set(generated ${CMAKE_CURRENT_BINARY_DIR}/generated)
file(READ ${PROJECT_SOURCE_DIR}/configs/generate.yaml YK6D_GENERATE_YAML)
file(CONFIGURE OUTPUT ${generated}/generate_yaml.hpp
     CONTENT "// Generated from configs/generate.yaml by CMake.\n#pragma once\nstatic const char* const kGenerateYaml = R\"yk6d(@YK6D_GENERATE_YAML@)yk6d\";\n"
     @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/configs/generate.yaml)

add_library(yk6d_generator STATIC
  src/config.cpp src/scene.cpp src/labels.cpp src/augment.cpp src/generator.cpp src/pipeline.cpp
  src/bop_common.cpp src/bop_writer.cpp src/bop_reader.cpp src/bop_source.cpp src/backgrounds.cpp src/check_labels.cpp src/shard.cpp)
target_include_directories(yk6d_generator PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include PRIVATE ${generated})
target_link_libraries(yk6d_generator
  PUBLIC yk6d_core yk6d_geometry yk6d_model yk6d_renderer opencv_core
  PRIVATE opencv_imgproc opencv_imgcodecs nlohmann_json::nlohmann_json yk6d_config Threads::Threads yk6d_warnings)
