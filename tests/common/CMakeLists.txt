vl_add_gtest(common_tests SOURCES test_config.cpp LIBS vorloop::common LABELS "unit;fast")
