# A project outside the tree that uses an installed skystitch: checks that the package installs
# and exports a usable skystitch::skystitch target (run by the install_consumer test).
cmake_minimum_required(VERSION 3.22)
project(skystitch_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(skystitch 0.1 REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE skystitch::skystitch)
