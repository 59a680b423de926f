# api: libyk6d.so, the embedding API (include/yk6d/yk6d.hpp: PoseEstimator). Installed with its CMake package,
# so another project writes find_package(yk6d) and links yk6d::yk6d (examples/estimate_pose). The libraries
# behind it are linked in privately: its interface is OpenCV's core and Eigen, not LibTorch.
add_library(yk6d_api SHARED src/pose_estimator.cpp)
add_library(yk6d::yk6d ALIAS yk6d_api)
set_target_properties(yk6d_api PROPERTIES OUTPUT_NAME yk6d EXPORT_NAME yk6d VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
target_include_directories(yk6d_api
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${PROJECT_BINARY_DIR}/generated)  # yk6d_version.hpp
target_link_libraries(yk6d_api
  PUBLIC opencv_core Eigen3::Eigen
  PRIVATE yk6d_trainer yk6d_geometry yk6d_core opencv_imgproc yk6d_warnings)

include(CMakePackageConfigHelpers)
install(TARGETS yk6d_api EXPORT yk6dTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(FILES include/yk6d/yk6d.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/yk6d)
install(EXPORT yk6dTargets NAMESPACE yk6d:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/yk6d)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/yk6dConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/yk6dConfig.cmake
                              INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/yk6d)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/yk6dConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/yk6dConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/yk6dConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/yk6d)
