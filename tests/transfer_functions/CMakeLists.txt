vl_add_gtest(tf_math_tests SOURCES test_vor_tfs.cpp LIBS vorloop::tf LABELS "unit;fast" TIMEOUT 30)
