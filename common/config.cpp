#include "common/config.h"

#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

namespace vorloop {

namespace {
std::string Quote(const YAML::Node& n) {
  if (n.IsScalar()) return "'" + n.Scalar() + "'";
  if (n.IsSequence()) return "a sequence";
  if (n.IsMap()) return "a mapping";
  return "null";
}
// yaml-cpp keeps the first of two equal keys and drops the second without a word; a config where
// a key is given twice is ambiguous, so it is refused. Keys must be scalars (the readers look keys
// up by name). Iterative, with a depth limit, so that no input can exhaust the stack.
void CheckKeys(const YAML::Node& root, const std::string& source) {
  constexpr std::size_t kMaxDepth = 64;
  struct Item {
    YAML::Node node;
    std::size_t depth;
  };
  constexpr std::size_t kMaxNodes = 1'000'000;  // aliases can expand a short text exponentially
  std::vector<Item> pending{{root, 0}};
  for (std::size_t visited = 0; !pending.empty(); ++visited) {
    const Item item = pending.back();
    pending.pop_back();
    if (visited > kMaxNodes) {
      throw ConfigError(source + ": more than " + std::to_string(kMaxNodes) +
                        " values (after expanding aliases); not a config");
    }
    const YAML::Node& n = item.node;
    if (item.depth > kMaxDepth) {
      throw ConfigError(source + ":" + std::to_string(n.Mark().line + 1) + ": nested deeper than " +
                        std::to_string(kMaxDepth) + " levels");
    }
    if (n.IsMap()) {
      std::map<std::string, int> line_of;
      for (const auto& kv : n) {
        const int line = kv.first.Mark().line + 1;
        if (!kv.first.IsScalar()) {
          throw ConfigError(source + ":" + std::to_string(line) +
                            ": a key must be a plain name, found " + Quote(kv.first));
        }
        const auto [it, fresh] = line_of.emplace(kv.first.Scalar(), line);
        if (!fresh) {
          throw ConfigError(source + ":" + std::to_string(line) + ": key '" + kv.first.Scalar() +
                            "' is given twice (first on line " + std::to_string(it->second) +
                            "); remove one");
        }
        pending.push_back({kv.second, item.depth + 1});
      }
    } else if (n.IsSequence()) {
      for (const auto& e : n) pending.push_back({e, item.depth + 1});
    }
  }
}

template <class T>
std::string RangeText(T lo, T hi) {
  std::ostringstream s;
  s << "[" << lo << ", " << hi << "]";
  return s.str();
}
}  // namespace

ConfigNode::ConfigNode(YAML::Node node, std::shared_ptr<const std::string> file, std::string path,
                       std::shared_ptr<std::set<std::string>> used)
    : node_(std::move(node)),
      file_(std::move(file)),
      path_(std::move(path)),
      used_(std::move(used)) {}

ConfigNode ConfigNode::LoadFile(const std::filesystem::path& file) {
  if (std::filesystem::is_directory(file))
    throw ConfigError(file.string() + ": is a directory; expected a YAML config file");
  std::ifstream in(file);
  if (!in) throw ConfigError(file.string() + ": cannot open config file");
  std::stringstream text;
  text << in.rdbuf();
  return LoadString(text.str(), file.string());
}

ConfigNode ConfigNode::LoadString(std::string_view text, std::string source_name) {
  YAML::Node root;
  try {
    root = YAML::Load(std::string(text));
  } catch (const YAML::Exception& e) {
    throw ConfigError(source_name + ":" + std::to_string(e.mark.line + 1) +
                      ": YAML syntax error: " + e.msg);
  }
  if (root && !root.IsNull() && !root.IsMap())
    throw ConfigError(source_name + ":1: the document must be a mapping of keys to values");
  if (root) CheckKeys(root, source_name);
  if (!root || root.IsNull()) root = YAML::Node(YAML::NodeType::Map);
  return ConfigNode(root, std::make_shared<const std::string>(std::move(source_name)), "",
                    std::make_shared<std::set<std::string>>());
}

std::string ConfigNode::KeyPath(std::string_view key) const {
  if (key.empty()) return path_;
  return path_.empty() ? std::string(key) : path_ + "." + std::string(key);
}

int ConfigNode::LineOf(const YAML::Node& n) const {
  if (n && n.Mark().line >= 0) return n.Mark().line + 1;
  if (node_ && node_.Mark().line >= 0) return node_.Mark().line + 1;
  return 1;
}

std::string ConfigNode::Where(std::string_view key) const {
  // const operator[]: no zombie node for an absent key, and a Node is bound once (yaml-cpp's
  // assignment would write through an existing node).
  const YAML::Node& cn = node_;
  const YAML::Node n = (!key.empty() && node_.IsMap()) ? cn[std::string(key)] : YAML::Node();
  const std::string kp = KeyPath(key);
  return *file_ + ":" + std::to_string(LineOf(n)) + ": key '" + (kp.empty() ? "<root>" : kp) + "'";
}

void ConfigNode::Fail(std::string_view key, std::string_view message) const {
  throw ConfigError(Where(key) + ": " + std::string(message));
}

bool ConfigNode::Has(std::string_view key) const {
  return node_.IsMap() && node_[std::string(key)].IsDefined();
}

YAML::Node ConfigNode::Get(std::string_view key) const {
  if (!node_.IsMap()) Fail({}, "expected a mapping of keys to values, found " + Quote(node_));
  // Record every key asked for, present or not: that is the list of known keys for messages.
  used_->insert(KeyPath(key));
  return node_[std::string(key)];
}

ConfigNode ConfigNode::Child(std::string_view key) const {
  YAML::Node n = Get(key);
  if (!n.IsDefined()) Fail(key, "is required but missing");
  if (!n.IsMap()) Fail(key, "expected a mapping, found " + Quote(n));
  return ConfigNode(n, file_, KeyPath(key), used_);
}

std::vector<ConfigNode> ConfigNode::Sequence(std::string_view key) const {
  YAML::Node n = Get(key);
  if (!n.IsDefined()) return {};
  if (!n.IsSequence()) Fail(key, "expected a sequence, found " + Quote(n));
  return ConfigNode(n, file_, KeyPath(key), used_).Elements();
}

std::vector<ConfigNode> ConfigNode::Elements() const {
  std::vector<ConfigNode> out;
  if (!node_.IsSequence()) Fail({}, "expected a sequence, found " + Quote(node_));
  for (std::size_t i = 0; i < node_.size(); ++i)
    out.push_back(ConfigNode(node_[i], file_, path_ + "[" + std::to_string(i) + "]", used_));
  return out;
}

std::vector<std::string> ConfigNode::Keys() const {
  std::vector<std::string> keys;
  if (!node_.IsMap()) return keys;
  for (const auto& kv : node_) keys.push_back(kv.first.as<std::string>());
  return keys;
}

double ConfigNode::AsDouble(double lo, double hi) const {
  if (!node_.IsScalar()) Fail({}, "expected a number, found " + Quote(node_));
  double v = 0;
  try {
    v = node_.as<double>();
  } catch (const YAML::Exception&) {
    Fail({},
         "value " + Quote(node_) + " is not a number; expected a number in " + RangeText(lo, hi));
  }
  if (!std::isfinite(v) || v < lo || v > hi)
    Fail({}, "value " + node_.Scalar() + " is out of range " + RangeText(lo, hi));
  return v;
}

int64_t ConfigNode::AsInt(int64_t lo, int64_t hi) const {
  if (!node_.IsScalar()) Fail({}, "expected an integer, found " + Quote(node_));
  int64_t v = 0;
  try {
    v = node_.as<int64_t>();
  } catch (const YAML::Exception&) {
    Fail({}, "value " + Quote(node_) + " is not an integer; expected an integer in " +
                 RangeText(lo, hi));
  }
  if (v < lo || v > hi)
    Fail({}, "value " + node_.Scalar() + " is out of range " + RangeText(lo, hi));
  return v;
}

std::string ConfigNode::AsString() const {
  if (!node_.IsScalar()) Fail({}, "expected a string, found " + Quote(node_));
  return node_.Scalar();
}

void ConfigNode::Read(std::string_view key, double* value, double lo, double hi) const {
  YAML::Node n = Get(key);
  if (!n.IsDefined()) return;
  *value = ConfigNode(n, file_, KeyPath(key), used_).AsDouble(lo, hi);
}

void ConfigNode::Read(std::string_view key, int64_t* value, int64_t lo, int64_t hi) const {
  YAML::Node n = Get(key);
  if (!n.IsDefined()) return;
  *value = ConfigNode(n, file_, KeyPath(key), used_).AsInt(lo, hi);
}

void ConfigNode::Read(std::string_view key, int* value, int lo, int hi) const {
  int64_t v = *value;
  Read(key, &v, lo, hi);
  *value = static_cast<int>(v);
}

void ConfigNode::Read(std::string_view key, uint64_t* value) const {
  YAML::Node n = Get(key);
  if (!n.IsDefined()) return;
  ConfigNode c(n, file_, KeyPath(key), used_);
  if (!n.IsScalar()) c.Fail({}, "expected a non-negative integer, found " + Quote(n));
  try {
    if (!n.Scalar().empty() && n.Scalar()[0] == '-') throw YAML::Exception(n.Mark(), "negative");
    *value = n.as<uint64_t>();
  } catch (const YAML::Exception&) {
    c.Fail({}, "value " + Quote(n) + " is not a non-negative integer");
  }
}

void ConfigNode::Read(std::string_view key, bool* value) const {
  YAML::Node n = Get(key);
  if (!n.IsDefined()) return;
  try {
    *value = n.as<bool>();
  } catch (const YAML::Exception&) {
    ConfigNode(n, file_, KeyPath(key), used_)
        .Fail({}, "value " + Quote(n) + " is not a boolean; expected true or false");
  }
}

void ConfigNode::Read(std::string_view key, std::string* value) const {
  YAML::Node n = Get(key);
  if (!n.IsDefined()) return;
  *value = ConfigNode(n, file_, KeyPath(key), used_).AsString();
}

void ConfigNode::ReadChoice(std::string_view key, std::string* value,
                            std::initializer_list<std::string_view> allowed) const {
  std::string v = *value;
  Read(key, &v);
  for (auto a : allowed)
    if (a == v) {
      *value = v;
      return;
    }
  std::string list;
  for (auto a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
  Fail(key, "value '" + v + "' is not one of: " + list);
}

void ConfigNode::Read(std::string_view key, std::vector<double>* value, double lo,
                      double hi) const {
  YAML::Node n = Get(key);
  if (!n.IsDefined()) return;
  ConfigNode c(n, file_, KeyPath(key), used_);
  std::vector<double> out;
  for (const auto& e : c.Elements()) out.push_back(e.AsDouble(lo, hi));
  *value = std::move(out);
}

std::string ConfigNode::SubtreeYaml(std::string_view key, int* line) const {
  YAML::Node n = Get(key);
  if (!n.IsDefined()) return {};
  for (const std::string& k : ConfigNode(n, file_, KeyPath(key), used_).Keys())
    used_->insert(KeyPath(key) + "." + k);
  if (line) *line = LineOf(n);
  YAML::Emitter out;
  out << n;
  return out.c_str();
}

double ConfigNode::RequireDouble(std::string_view key, double lo, double hi) const {
  if (!Has(key)) Fail(key, "is required but missing; expected a number in " + RangeText(lo, hi));
  double v = 0;
  Read(key, &v, lo, hi);
  return v;
}

int64_t ConfigNode::RequireInt(std::string_view key, int64_t lo, int64_t hi) const {
  if (!Has(key)) Fail(key, "is required but missing; expected an integer in " + RangeText(lo, hi));
  int64_t v = 0;
  Read(key, &v, lo, hi);
  return v;
}

std::string ConfigNode::RequireString(std::string_view key) const {
  if (!Has(key)) Fail(key, "is required but missing; expected a string");
  std::string v;
  Read(key, &v);
  return v;
}

void ConfigNode::RequireAllKeysUsed(std::initializer_list<std::string_view> extra_known) const {
  if (!node_.IsMap()) return;
  std::vector<std::string> known;
  const std::string prefix = path_.empty() ? "" : path_ + ".";
  for (const auto& p : *used_) {
    if (p.size() <= prefix.size() || p.compare(0, prefix.size(), prefix) != 0) continue;
    const std::string rest = p.substr(prefix.size());
    if (rest.find('.') == std::string::npos && rest.find('[') == std::string::npos)
      known.push_back(rest);
  }
  for (auto e : extra_known) known.emplace_back(e);
  for (const auto& kv : node_) {
    const std::string k = kv.first.as<std::string>();
    if (used_->count(KeyPath(k))) continue;
    bool extra = false;
    for (auto e : extra_known) extra = extra || (e == k);
    if (extra) continue;
    std::string list;
    for (const auto& s : known) list += (list.empty() ? "" : ", ") + s;
    throw ConfigError(*file_ + ":" + std::to_string(LineOf(kv.first)) + ": unknown key '" +
                      KeyPath(k) + "'" + (list.empty() ? "" : "; known keys here: " + list));
  }
}

}  // namespace vorloop
