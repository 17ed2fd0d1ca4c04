# vorloop::orchestrator: the barrier loop (TF -> brain -> TF -> body -> TF), plugin host, results.
add_library(vorloop_orchestrator STATIC trial_metrics.cpp)
add_library(vorloop::orchestrator ALIAS vorloop_orchestrator)
target_include_directories(vorloop_orchestrator PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(vorloop_orchestrator PUBLIC vorloop::common PRIVATE vorloop::build_flags)
