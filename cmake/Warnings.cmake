# yk6d_warnings: an interface target every yk6d library links to get the project's warning set.
add_library(yk6d_warnings INTERFACE)
target_compile_options(yk6d_warnings INTERFACE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wall -Wextra -Wpedantic>
  $<$<CXX_COMPILER_ID:GNU>:-Wshadow=local>  # clang has no =local, and its -Wshadow is far wider
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wnon-virtual-dtor -Wcast-align -Woverloaded-virtual -Wno-unused-parameter
    -Wno-missing-field-initializers>
  $<$<BOOL:${YK6D_WERROR}>:-Werror>)
