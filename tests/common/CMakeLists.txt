vl_add_gtest(common_tests SOURCES test_config.cpp test_sha256.cpp test_server_args.cpp test_state_io.cpp LIBS vorloop::common LABELS "unit;fast")

# The one counting replacement of the global operator new, for the allocation-free loop tests of
# every room. Link it only into test binaries that count allocations: it replaces operator new for
# the whole binary.
add_library(vorloop_test_alloc_counter STATIC alloc_counter.cpp)
add_library(vorloop::test_alloc_counter ALIAS vorloop_test_alloc_counter)
target_include_directories(vorloop_test_alloc_counter PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(vorloop_test_alloc_counter PRIVATE vorloop::build_flags)
add_subdirectory(mcap)  # mcap_tests: the MCAP writer/reader
