# A camera (or video) loop on the installed yk6d package: a grabber thread keeps the newest frame, the loop
# estimates on it and prints poses and per-frame latency.
#   cmake --install build --prefix /opt/yk6d
#   cmake -S examples/camera_loop -B build-camera -DCMAKE_PREFIX_PATH=/opt/yk6d && cmake --build build-camera
#   OMP_WAIT_POLICY=PASSIVE GOMP_SPINCOUNT=3000 OPENBLAS_NUM_THREADS=1 build-camera/camera_loop best.pt 0 fx,fy,cx,cy       (0: /dev/video0; or a video file)
cmake_minimum_required(VERSION 3.22)
project(camera_loop LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(yk6d 0.1 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core videoio)
find_package(Threads REQUIRED)

add_executable(camera_loop main.cpp)
target_link_libraries(camera_loop PRIVATE yk6d::yk6d opencv_videoio Threads::Threads)
