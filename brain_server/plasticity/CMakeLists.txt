# vorloop_brain_plasticity: the PF→PC and MF→VN long-term plasticity rules (spec section 5).
add_library(vorloop_brain_plasticity STATIC plasticity.cpp)
add_library(vorloop::brain_plasticity ALIAS vorloop_brain_plasticity)
target_include_directories(vorloop_brain_plasticity PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_features(vorloop_brain_plasticity PUBLIC cxx_std_20)
target_link_libraries(vorloop_brain_plasticity PRIVATE vorloop::build_flags)
