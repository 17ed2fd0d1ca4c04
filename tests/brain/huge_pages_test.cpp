// The decision of brain_server's re-exec onto a huge-page heap (brain_server/huge_pages.h).
#include "brain_server/huge_pages.h"

#include <gtest/gtest.h>

namespace vorloop::brain {
namespace {

const std::string kMadvise = "always [madvise] never";

TEST(HugePages, AddsTheTunableOnlyWhereTheKernelGivesHugePagesOnRequest) {
  EXPECT_EQ(HugePageTunables(nullptr, kMadvise, nullptr), "glibc.malloc.hugetlb=1");
  EXPECT_EQ(HugePageTunables("", kMadvise, nullptr), "glibc.malloc.hugetlb=1");
  // "always": every large region gets them anyway; "never" or unreadable: the tunable cannot help.
  EXPECT_EQ(HugePageTunables(nullptr, "[always] madvise never", nullptr), std::nullopt);
  EXPECT_EQ(HugePageTunables(nullptr, "always madvise [never]", nullptr), std::nullopt);
  EXPECT_EQ(HugePageTunables(nullptr, "", nullptr), std::nullopt);
}

TEST(HugePages, KeepsOtherTunablesAndNeverLoops) {
  EXPECT_EQ(HugePageTunables("glibc.malloc.arena_max=2", kMadvise, nullptr),
            "glibc.malloc.arena_max=2:glibc.malloc.hugetlb=1");
  // Already there (the re-executed process, or the user's own choice, 0 included): run as is.
  EXPECT_EQ(HugePageTunables("glibc.malloc.hugetlb=1", kMadvise, nullptr), std::nullopt);
  EXPECT_EQ(HugePageTunables("glibc.malloc.arena_max=2:glibc.malloc.hugetlb=0", kMadvise, nullptr),
            std::nullopt);
}

TEST(HugePages, VlHugePagesZeroSwitchesItOff) {
  EXPECT_EQ(HugePageTunables(nullptr, kMadvise, "0"), std::nullopt);
  EXPECT_EQ(HugePageTunables(nullptr, kMadvise, "1"), "glibc.malloc.hugetlb=1");
}

}  // namespace
}  // namespace vorloop::brain
