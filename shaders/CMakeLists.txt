# GLSL -> SPIR-V at build time (glslangValidator), embedded as uint32_t arrays in a generated header,
# so the installed binary needs no shader files.
# Each entry: source file, output name, extra glslang flags.
set(YK6D_SHADERS
  "mesh.vert|mesh_vert|"
  "mesh.geom|mesh_geom|"
  "mesh.frag|mesh_frag|"
  "mesh.frag|mesh_frag_nogeom|-DYK6D_NO_GEOMETRY_STAGE"
  "background.vert|background_vert|"
  "background.frag|background_frag|")
set(generated_dir ${CMAKE_CURRENT_BINARY_DIR}/include/yk6d/shaders)
file(MAKE_DIRECTORY ${generated_dir})
set(headers)
foreach(entry ${YK6D_SHADERS})
  string(REPLACE "|" ";" parts "${entry}")
  list(GET parts 0 src)
  list(GET parts 1 var)
  list(GET parts 2 flags)
  set(out ${generated_dir}/${var}.h)
  add_custom_command(
    OUTPUT ${out}
    COMMAND ${GLSLANG_VALIDATOR} -V --target-env vulkan1.2 --quiet ${flags} --vn spv_${var}
            -I${CMAKE_CURRENT_SOURCE_DIR} -o ${out} ${CMAKE_CURRENT_SOURCE_DIR}/${src}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${src} ${CMAKE_CURRENT_SOURCE_DIR}/common.glsl
    COMMENT "glslang: ${src} -> SPIR-V"
    VERBATIM)
  list(APPEND headers ${out})
endforeach()
add_custom_target(yk6d_shaders_spv DEPENDS ${headers})
add_library(yk6d_shaders INTERFACE)
target_include_directories(yk6d_shaders INTERFACE ${CMAKE_CURRENT_BINARY_DIR}/include)
add_dependencies(yk6d_shaders yk6d_shaders_spv)
