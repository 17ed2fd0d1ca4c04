# Installed package for building TF plugins out of tree: find_package(vorloop_tf) gives the
# header-only target vorloop::tf_sdk (abi/vorloop_tf.h and the sdk/ helpers) and the function
# vorloop_add_tf_plugin().
get_filename_component(_vl_tf_prefix "${CMAKE_CURRENT_LIST_DIR}/../../.." ABSOLUTE)
if(NOT TARGET vorloop::tf_sdk)
  add_library(vorloop::tf_sdk INTERFACE IMPORTED)
  set_target_properties(vorloop::tf_sdk PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES "${_vl_tf_prefix}/include"
    INTERFACE_COMPILE_FEATURES cxx_std_20)
endif()
include(${CMAKE_CURRENT_LIST_DIR}/vorloop_tf_plugin.cmake)
unset(_vl_tf_prefix)
