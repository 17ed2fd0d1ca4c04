// Typed, validated reading of YAML configuration files.
//
// Every room parses its own sub-config through ConfigNode, so that every error a user can cause in
// a config names the file, the line, the full key path, the offending value and what was expected:
//   configs/brain/cerebellum.yaml:12: key 'populations.grc.size': value -3 is out of range [1,
//   10000000]
// Unknown keys are errors too (RequireAllKeysUsed), so a typo never silently falls back to a
// default.
#pragma once

#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <memory>
#include <set>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <yaml-cpp/yaml.h>

namespace vorloop {

/// Thrown for every invalid configuration; what() is a complete, user-facing message.
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A view of one YAML node plus where it came from (file, key path). Copyable and cheap.
/// Reads are by key on mappings; every key read is marked as used, so that RequireAllKeysUsed()
/// can reject the keys nobody asked for. Not thread-safe; used at configuration time only.
class ConfigNode {
 public:
  /// Parses a file. Throws ConfigError naming the file (and line, for syntax errors).
  static ConfigNode LoadFile(const std::filesystem::path& file);
  /// Parses text; `source_name` stands in for the file name in messages.
  static ConfigNode LoadString(std::string_view text, std::string source_name);

  bool Has(std::string_view key) const;
  bool IsMap() const { return node_.IsMap(); }
  bool IsSequence() const { return node_.IsSequence(); }
  bool IsNull() const { return !node_ || node_.IsNull(); }

  /// The mapping under `key`; throws if absent or not a mapping.
  ConfigNode Child(std::string_view key) const;
  /// Elements of the sequence under `key` (empty if the key is absent). Throws if not a sequence.
  std::vector<ConfigNode> Sequence(std::string_view key) const;
  /// Elements of this node if it is a sequence.
  std::vector<ConfigNode> Elements() const;
  /// Keys of this mapping, in file order (marks none as used).
  std::vector<std::string> Keys() const;

  // Optional scalar reads: if `key` is present, parse it into *value (checking type and range) and
  // mark it used; if absent, leave *value (the default) untouched. Ranges are inclusive.
  void Read(std::string_view key, double* value, double lo, double hi) const;
  void Read(std::string_view key, int64_t* value, int64_t lo, int64_t hi) const;
  void Read(std::string_view key, int* value, int lo, int hi) const;
  void Read(std::string_view key, uint64_t* value) const;
  void Read(std::string_view key, bool* value) const;
  void Read(std::string_view key, std::string* value) const;
  /// Like Read(string) but the value must be one of `allowed`.
  void ReadChoice(std::string_view key, std::string* value,
                  std::initializer_list<std::string_view> allowed) const;
  /// A sequence of numbers, each within [lo, hi].
  void Read(std::string_view key, std::vector<double>* value, double lo, double hi) const;

  /// Required variants: throw if the key is absent.
  double RequireDouble(std::string_view key, double lo, double hi) const;
  int64_t RequireInt(std::string_view key, int64_t lo, int64_t hi) const;
  std::string RequireString(std::string_view key) const;

  /// The subtree under `key` as YAML text ("" if absent), marked used as a whole: for sub-configs
  /// that another component validates itself (e.g. a plugin's parameters). `line` receives its line
  /// (1-based).
  std::string SubtreeYaml(std::string_view key, int* line = nullptr) const;
  /// Line (1-based) of this node in its file.
  int line() const { return LineOf(node_); }

  /// This node as a scalar (for sequence elements).
  double AsDouble(double lo, double hi) const;
  int64_t AsInt(int64_t lo, int64_t hi) const;
  std::string AsString() const;

  /// Throws ConfigError for the first key of this mapping that no Read/Child/Sequence asked for,
  /// listing the keys that are known here. Call after reading a mapping.
  void RequireAllKeysUsed(std::initializer_list<std::string_view> extra_known = {}) const;

  /// "file:line: key 'a.b'" for messages about this node or one of its keys.
  std::string Where(std::string_view key = {}) const;
  /// Throws ConfigError("<Where(key)>: <message>").
  [[noreturn]] void Fail(std::string_view key, std::string_view message) const;

  const std::string& file() const { return *file_; }
  const std::string& path() const { return path_; }

 private:
  ConfigNode(YAML::Node node, std::shared_ptr<const std::string> file, std::string path,
             std::shared_ptr<std::set<std::string>> used);
  YAML::Node Get(std::string_view key) const;  // marks used; null node if absent
  std::string KeyPath(std::string_view key) const;
  int LineOf(const YAML::Node& n) const;

  YAML::Node node_;
  std::shared_ptr<const std::string> file_;
  std::string path_;                             // dotted key path of this node ("" for the root)
  std::shared_ptr<std::set<std::string>> used_;  // shared by all views of one document
};

}  // namespace vorloop
