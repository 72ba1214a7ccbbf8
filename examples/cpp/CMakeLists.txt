# The C ABI's examples, built against an installed vastworld:
#   cmake -S examples/cpp -B build -DCMAKE_PREFIX_PATH=PREFIX && cmake --build build
cmake_minimum_required(VERSION 3.16)
project(vastworld_examples LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(vastworld 0.1 CONFIG REQUIRED)

add_executable(render render.cpp)
target_link_libraries(render PRIVATE vastworld::vastworld)
target_compile_options(render PRIVATE -Wall -Wextra -Werror)

add_executable(render_static render.cpp)
target_link_libraries(render_static PRIVATE vastworld::vastworld_static)
target_compile_options(render_static PRIVATE -Wall -Wextra -Werror)

add_executable(views views.cpp)
target_link_libraries(views PRIVATE vastworld::vastworld)
target_compile_options(views PRIVATE -Wall -Wextra -Werror)
