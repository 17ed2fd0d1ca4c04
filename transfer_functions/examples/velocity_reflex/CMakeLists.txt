# The example TF plugin. Builds in-tree (as part of vorloop) and out of tree against an installed
# vorloop TF SDK:
#   cmake -S transfer_functions/examples/velocity_reflex -B build-ex -DCMAKE_PREFIX_PATH=<prefix>
cmake_minimum_required(VERSION 3.20)
project(vorloop_tf_example_velocity_reflex LANGUAGES CXX)

if(NOT TARGET vorloop::tf_sdk)  # out of tree
  set(CMAKE_CXX_STANDARD 20)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
  find_package(vorloop_tf REQUIRED)
endif()
find_package(yaml-cpp REQUIRED)

vorloop_add_tf_plugin(vl_tf_velocity_reflex SOURCES velocity_reflex.cpp)
target_link_libraries(vl_tf_velocity_reflex PRIVATE yaml-cpp)
if(TARGET vorloop::build_flags)
  target_link_libraries(vl_tf_velocity_reflex PRIVATE vorloop::build_flags)
endif()
