# A downstream project that uses an installed gfm (README.md).
cmake_minimum_required(VERSION 3.18)
project(gfm_example LANGUAGES CXX)

find_package(gfm REQUIRED)

add_executable(match_two match_two.cpp)
# gfm::gfm brings the headers, C++17, Eigen, OpenMP and the libraries gfm links against.
target_link_libraries(match_two PRIVATE gfm::gfm)
