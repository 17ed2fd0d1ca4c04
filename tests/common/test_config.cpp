#include <gtest/gtest.h>

#include <regex>

#include "common/config.h"

namespace {

using vorloop::ConfigError;
using vorloop::ConfigNode;

// Expects `stmt` to throw ConfigError whose message matches `pattern`.
#define EXPECT_CONFIG_ERROR(stmt, pattern)                                       \
  do {                                                                           \
    try {                                                                        \
      stmt;                                                                      \
      ADD_FAILURE() << "expected ConfigError matching " << pattern;              \
    } catch (const ConfigError& e) {                                             \
      EXPECT_TRUE(std::regex_search(e.what(), std::regex(pattern))) << e.what(); \
    }                                                                            \
  } while (0)

// issue 11, defect 8: yaml-cpp keeps the first of two equal keys; the config reader refuses both.
TEST(Config, RefusesDuplicateKeysDeepNestingAndDirectories) {
  EXPECT_CONFIG_ERROR(ConfigNode::LoadString("a: 1\nb: 2\na: 3\n", "t.yaml"),
                      "^t\\.yaml:3: key 'a' is given twice \\(first on line 1\\)");
  EXPECT_CONFIG_ERROR(ConfigNode::LoadString("s:\n  - {x: 1, x: 2}\n", "t.yaml"),
                      "^t\\.yaml:2: key 'x' is given twice");
  EXPECT_CONFIG_ERROR(ConfigNode::LoadString("? [1, 2]\n: 3\n", "t.yaml"),
                      "a key must be a plain name");
  EXPECT_CONFIG_ERROR(
      ConfigNode::LoadString("a: " + std::string(100, '[') + std::string(100, ']'), "t.yaml"),
      "nested deeper than 64 levels");
  EXPECT_CONFIG_ERROR(ConfigNode::LoadFile("/tmp"), "is a directory; expected a YAML config file");
}

TEST(Config, ReadsTypedValuesAndKeepsDefaults) {
  auto c = ConfigNode::LoadString("a: 2.5\nsub:\n  n: 7\n  flag: true\n", "t.yaml");
  double a = 0, missing = 9;
  c.Read("a", &a, 0, 10);
  c.Read("b", &missing, 0, 10);
  EXPECT_EQ(a, 2.5);
  EXPECT_EQ(missing, 9);
  auto sub = c.Child("sub");
  int64_t n = 0;
  bool flag = false;
  sub.Read("n", &n, 0, 100);
  sub.Read("flag", &flag);
  EXPECT_EQ(n, 7);
  EXPECT_TRUE(flag);
  EXPECT_NO_THROW(sub.RequireAllKeysUsed());
  EXPECT_NO_THROW(c.RequireAllKeysUsed());
}

TEST(Config, OutOfRangeNamesFileLineKeyValueAndRange) {
  auto c = ConfigNode::LoadString("x: 1\nsub:\n  size: -3\n", "net.yaml");
  int64_t size = 1;
  EXPECT_CONFIG_ERROR(c.Child("sub").Read("size", &size, 1, 1000),
                      "net\\.yaml:3: key 'sub\\.size': value -3 is out of range \\[1, 1000\\]");
}

TEST(Config, WrongTypeIsReported) {
  auto c = ConfigNode::LoadString("rate: fast\n", "r.yaml");
  double r = 0;
  EXPECT_CONFIG_ERROR(c.Read("rate", &r, 0, 1),
                      "r\\.yaml:1: key 'rate': value 'fast' is not a number");
}

TEST(Config, UnknownKeyListsKnownKeys) {
  auto c = ConfigNode::LoadString("seed: 1\nsede: 2\n", "e.yaml");
  int64_t seed = 0;
  c.Read("seed", &seed, 0, 100);
  EXPECT_CONFIG_ERROR(c.RequireAllKeysUsed(),
                      "e\\.yaml:2: unknown key 'sede'; known keys here: seed");
}

TEST(Config, SyntaxErrorNamesLine) {
  EXPECT_CONFIG_ERROR(ConfigNode::LoadString("a: [1, 2\nb: 3\n", "s.yaml"),
                      "s\\.yaml:[0-9]+: YAML syntax error");
}

TEST(Config, ChoiceListsAllowedValues) {
  auto c = ConfigNode::LoadString("mode: fixd\n", "m.yaml");
  std::string mode = "fixed";
  EXPECT_CONFIG_ERROR(c.ReadChoice("mode", &mode, {"fixed", "adaptive"}),
                      "m\\.yaml:1: key 'mode': value 'fixd' is not one of: fixed, adaptive");
}

TEST(Config, MissingFileIsAClearError) {
  EXPECT_CONFIG_ERROR(ConfigNode::LoadFile("/nonexistent/x.yaml"),
                      "/nonexistent/x\\.yaml: cannot open");
}

}  // namespace

namespace {
TEST(Config, RequiredMissingKeyIsAConfigErrorNamingTheKey) {
  auto c = vorloop::ConfigNode::LoadString("a: 1\n", "q.yaml");
  EXPECT_CONFIG_ERROR(c.RequireDouble("b", 0, 1), "q\\.yaml:1: key 'b': is required but missing");
  EXPECT_CONFIG_ERROR(c.Child("sub"), "key 'sub': is required but missing");
  EXPECT_CONFIG_ERROR(c.RequireString("name"), "key 'name': is required but missing");
}
}  // namespace
