vl_add_gtest(common_tests SOURCES test_config.cpp test_sha256.cpp test_server_args.cpp LIBS vorloop::common LABELS "unit;fast")
