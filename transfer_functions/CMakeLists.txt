# transfer_functions: the VOR transfer-function math (vorloop::tf), the C plugin ABI and its host.

# Pure math of spec section 6; linked by the plugins, the brain/body tests and tools.
add_library(vorloop_tf STATIC vor_tfs.cpp)
add_library(vorloop::tf ALIAS vorloop_tf)
target_link_libraries(vorloop_tf PUBLIC vorloop::common PRIVATE vorloop::build_flags)
target_compile_features(vorloop_tf PUBLIC cxx_std_20)
