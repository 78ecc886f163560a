#include "daemon/options/config_node.h"

#include <cmath>
#include <filesystem>
#include <set>
#include <type_traits>

#include "modules/common/files.h"

namespace touchdown {

StatusOr<YAML::Node> LoadYamlMap(const std::string& path) {
  // An empty or NUL world path resolves to the config's own folder (a config
  // fuzz found it): ReadTextFile refuses directories by name.
  auto text = ReadTextFile(path);
  if (!text.ok()) return text.status();
  YAML::Node doc;
  try {
    doc = YAML::Load(*text);
  } catch (const YAML::Exception& ex) {
    return Status::Error(path + ": " + ex.what());
  }
  if (!doc.IsMap()) return Status::Error(path + ": not a YAML map");
  return doc;
}

ConfigNode::ConfigNode(YAML::Node node, std::string path, std::shared_ptr<std::vector<std::string>> errors)
    : node_(std::move(node)), path_(std::move(path)), errors_(std::move(errors)) {
  if (node_ && !node_.IsNull() && !node_.IsMap()) errors_->push_back(path_ + " must be a map");
  // YAML lets a map name a key twice and keeps one of them silently (a
  // second `mode:` pasted below the first): refused, by path.
  if (node_ && node_.IsMap()) {
    std::set<std::string> seen;
    for (const auto& kv : node_) {
      if (!kv.first.IsScalar()) {
        errors_->push_back((path_.empty() ? std::string("the config") : path_) + " has a key that is not a name");
        continue;
      }
      const std::string key = kv.first.Scalar();
      if (!seen.insert(key).second) errors_->push_back("duplicate key '" + Path(key) + "'");
    }
  }
}

ConfigNode ConfigNode::Root(YAML::Node node, const std::string& file) {
  auto errors = std::make_shared<std::vector<std::string>>();
  ConfigNode root(node, "", errors);
  root.path_ = "";
  (void)file;
  return root;
}

bool ConfigNode::Has(const std::string& key) const { return node_ && node_.IsMap() && node_[key]; }

bool ConfigNode::HasValue(const std::string& key) {
  used_.insert(key);
  return Has(key) && !node_[key].IsNull();
}

ConfigNode ConfigNode::Child(const std::string& key) {
  used_.insert(key);
  return ConfigNode(Has(key) ? node_[key] : YAML::Node(), Path(key), errors_);
}

std::vector<ConfigNode> ConfigNode::Elements(const std::string& key) {
  used_.insert(key);
  std::vector<ConfigNode> out;
  if (!Has(key) || node_[key].IsNull()) return out;
  const YAML::Node list = node_[key];
  if (!list.IsSequence()) {
    errors_->push_back(Path(key) + " must be a list");
    return out;
  }
  for (size_t i = 0; i < list.size(); ++i) {
    const std::string path = Path(key) + "[" + std::to_string(i) + "]";
    if (!list[i].IsMap()) {
      errors_->push_back(path + " must be a map");
      continue;
    }
    out.emplace_back(list[i], path, errors_);
  }
  return out;
}

namespace {
// What a bad value is, for the message: its text, or its kind.
std::string Got(const YAML::Node& n) {
  if (n.IsScalar()) return ", got '" + n.Scalar() + "'";
  if (n.IsSequence()) return ", got a list";
  if (n.IsMap()) return ", got a map";
  return ", got nothing";
}

template <typename T>
bool Convert(const YAML::Node& n, T* out) {
  if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
    // Decimal only: YAML reads 010 as octal 8 and 0x10 as 16.
    const std::string& t = n.Scalar();
    size_t i = (!t.empty() && (t[0] == '-' || t[0] == '+')) ? 1 : 0;
    if (i == t.size() || (t.size() - i > 1 && t[i] == '0')) return false;
    for (; i < t.size(); ++i)
      if (t[i] < '0' || t[i] > '9') return false;
  }
  try {
    *out = n.as<T>();
    return true;
  } catch (const YAML::Exception&) {
    return false;
  }
}
template <typename T>
const char* Decimal() {
  return std::is_integral_v<T> && !std::is_same_v<T, bool> ? " (decimal digits, no leading zeros)" : "";
}
}  // namespace

#define TD_CONFIG_GET(TYPE, NAME)                                                          \
  void ConfigNode::Get(const std::string& key, TYPE* out) {                               \
    used_.insert(key);                                                                    \
    if (!Has(key)) return;                                                                \
    TYPE v{};                                                                             \
    if (!node_[key].IsScalar() || !Convert(node_[key], &v)) {                             \
      errors_->push_back(Path(key) + " must be " NAME + Decimal<TYPE>() + Got(node_[key])); \
      return;                                                                             \
    }                                                                                     \
    *out = v;                                                                             \
  }
TD_CONFIG_GET(int, "an integer")
TD_CONFIG_GET(uint64_t, "a non-negative integer")
TD_CONFIG_GET(bool, "true or false")
TD_CONFIG_GET(std::string, "a string")
#undef TD_CONFIG_GET

void ConfigNode::Get(const std::string& key, double* out) {
  used_.insert(key);
  if (!Has(key)) return;
  double v = 0;
  if (!node_[key].IsScalar() || !Convert(node_[key], &v) || !std::isfinite(v)) {
    errors_->push_back(Path(key) + " must be a finite number" + Got(node_[key]));
    return;
  }
  *out = v;
}

void ConfigNode::GetList(const std::string& key, size_t n, double* out) {
  used_.insert(key);
  if (!Has(key)) return;
  const YAML::Node l = node_[key];
  if (!l.IsSequence() || l.size() != n) {
    errors_->push_back(Path(key) + " must be a list of " + std::to_string(n) + " numbers" + Got(l));
    return;
  }
  std::vector<double> v(n);
  for (size_t k = 0; k < n; ++k) {
    if (!Convert(l[k], &v[k]) || !std::isfinite(v[k])) {
      errors_->push_back(Path(key) + "[" + std::to_string(k) + "] must be a finite number" + Got(l[k]));
      return;
    }
  }
  std::copy(v.begin(), v.end(), out);
}

void ConfigNode::GetList(const std::string& key, size_t n, int* out) {
  std::vector<double> v(n);
  for (size_t k = 0; k < n; ++k) v[k] = out[k];
  const size_t before = errors_->size();
  GetList(key, n, v.data());
  if (errors_->size() != before) return;
  for (size_t k = 0; k < n; ++k) {
    if (v[k] != std::floor(v[k])) {
      errors_->push_back(Path(key) + "[" + std::to_string(k) + "] must be an integer, got " + std::to_string(v[k]));
      return;
    }
    out[k] = static_cast<int>(v[k]);
  }
}

void ConfigNode::RejectUnknownKeys() {
  if (!node_ || !node_.IsMap()) return;
  for (const auto& kv : node_) {
    if (!kv.first.IsScalar()) continue;  // a complex key ("? {a: 1}"): the constructor named it
    const std::string key = kv.first.Scalar();
    if (!used_.count(key)) errors_->push_back("unknown key '" + Path(key) + "'");
  }
}

Status ConfigNode::status() const {
  if (errors_->empty()) return Status::Ok();
  std::string msg;
  for (const auto& e : *errors_) msg += (msg.empty() ? "" : "; ") + e;
  return Status::Error(msg);
}

}  // namespace touchdown
