# model: loading CAD models (assimp, tinygltf) into metres, re-centred, with diameter and symmetries.
add_library(yk6d_model STATIC src/model.cpp src/assets.cpp src/load_assimp.cpp src/load_gltf.cpp src/simplify.cpp src/primitives.cpp src/symmetry_finder.cpp)
target_include_directories(yk6d_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# TinyGLTF must come before assimp: assimp pulls in libdraco, which exports its own, ABI-incompatible copy of
# tinygltf::TinyGLTF. The dynamic linker binds to whichever library comes first in the NEEDED order; with
# draco first every glTF load failed ("one or more FS callback not set"). test_model's Formats.Gltf* and
# cli_test.sh's glTF check catch a regression.
target_link_libraries(yk6d_model
  PUBLIC yk6d_core yk6d_geometry
  PRIVATE meshoptimizer::meshoptimizer nanoflann::nanoflann TinyGLTF::TinyGLTF assimp::assimp opencv_core opencv_imgproc opencv_imgcodecs nlohmann_json::nlohmann_json
          yk6d_warnings)
target_compile_definitions(yk6d_model PRIVATE YK6D_SOURCE_ASSETS_DIR="${PROJECT_SOURCE_DIR}/assets")
