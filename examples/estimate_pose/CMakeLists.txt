# A standalone project that uses only the installed yk6d package:
#   cmake --install build --prefix /opt/yk6d
#   cmake -S examples/estimate_pose -B build-example -DCMAKE_PREFIX_PATH=/opt/yk6d && cmake --build build-example
#   build-example/estimate_pose best.pt image.png fx,fy,cx,cy
cmake_minimum_required(VERSION 3.22)
project(estimate_pose LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(yk6d 0.1 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)

add_executable(estimate_pose main.cpp)
target_link_libraries(estimate_pose PRIVATE yk6d::yk6d opencv_imgcodecs)
