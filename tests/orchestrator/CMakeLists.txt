vl_add_gtest(orchestrator_tests SOURCES test_trial_metrics.cpp LIBS vorloop::orchestrator LABELS "unit;fast")
