#pragma once
// Strict YAML reading for configs: every key read is recorded, unknown keys
// are errors, and type errors name the full key path ("flight.speed_mps").

#include <yaml-cpp/yaml.h>

#include <memory>
#include <set>
#include <string>
#include <vector>

#include "modules/common/status.h"

namespace touchdown {

// Parses `path` as YAML whose top level is a map; errors name the file.
StatusOr<YAML::Node> LoadYamlMap(const std::string& path);

class ConfigNode {
 public:
  ConfigNode(YAML::Node node, std::string path, std::shared_ptr<std::vector<std::string>> errors);
  static ConfigNode Root(YAML::Node node, const std::string& file);

  bool Has(const std::string& key) const;
  // For optional keys: marks the key read; true when it is present and not null (~).
  bool HasValue(const std::string& key);
  ConfigNode Child(const std::string& key);  // an absent child reads as empty
  // A list of maps: one node per element, its path "key[i]"; absent or ~:
  // none; anything but a list: an error naming the key.
  std::vector<ConfigNode> Elements(const std::string& key);
  // Leave `*out` unchanged when the key is absent; record an error on a type mismatch.
  void Get(const std::string& key, double* out);
  void Get(const std::string& key, int* out);
  void Get(const std::string& key, uint64_t* out);
  void Get(const std::string& key, bool* out);
  void Get(const std::string& key, std::string* out);
  void GetList(const std::string& key, size_t n, double* out);
  void GetList(const std::string& key, size_t n, int* out);

  // A value that read but is not allowed (an unknown enum name): an error naming the key path.
  void AddError(const std::string& key, const std::string& message) { errors_->push_back(Path(key) + ": " + message); }
  // Unknown keys in this map (not read by Get/Child) become errors.
  void RejectUnknownKeys();
  // All errors so far, joined; OK when none.
  Status status() const;

 private:
  std::string Path(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }
  YAML::Node node_;
  std::string path_;
  std::set<std::string> used_;
  std::shared_ptr<std::vector<std::string>> errors_;
};

}  // namespace touchdown
