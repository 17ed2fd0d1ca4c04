#include <gtest/gtest.h>

#include "common/sha256.h"

namespace {

TEST(Sha256, KnownVectors) {
  EXPECT_EQ(vorloop::Sha256OfString(""),
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(vorloop::Sha256OfString("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(Sha256, IncrementalEqualsOneShot) {
  vorloop::Sha256 h;
  h.Update("a");
  h.Update("bc");
  EXPECT_EQ(h.HexDigest(), vorloop::Sha256OfString("abc"));
}

TEST(Sha256, MissingFileNamesIt) {
  EXPECT_THROW(vorloop::Sha256OfFile("/nonexistent/file"), std::runtime_error);
}

}  // namespace
