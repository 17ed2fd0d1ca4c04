# tests/common/mcap: the MCAP writer, reader and Recover() (common/mcap).
find_package(ZLIB REQUIRED)  # the tests recompute CRCs with zlib, independently of the library
vl_add_gtest(mcap_tests
  SOURCES test_mcap.cpp
  LIBS vorloop::mcap vorloop::test_alloc_counter ZLIB::ZLIB
  LABELS "unit;fast"
  TIMEOUT 120)
