#include "daemon/options/key_table.h"

#include <map>

#include <yaml-cpp/yaml.h>

namespace touchdown {
namespace {

std::vector<std::string> Split(const std::string& path) {
  std::vector<std::string> parts;
  size_t start = 0;
  while (true) {
    const size_t dot = path.find('.', start);
    parts.push_back(path.substr(start, dot - start));
    if (dot == std::string::npos) return parts;
    start = dot + 1;
  }
}

}  // namespace

KeyTable& KeyTable::Add(const std::string& path, Field field) {
  entries_.push_back({path,
                      [field](ConfigNode& n, const std::string& key) {
                        std::visit([&](auto* p) { n.Get(key, p); }, field);
                      },
                      [field](YAML::Emitter& e) { std::visit([&](auto* p) { e << *p; }, field); }});
  return *this;
}

namespace {

// A fixed-length list of numbers bound to fields of type T (double or int).
template <typename T>
std::pair<KeyTable::Reader, KeyTable::Writer> ListEntry(std::vector<T*> fields) {
  KeyTable::Reader read = [fields](ConfigNode& n, const std::string& key) {
    std::vector<T> v;
    for (T* f : fields) v.push_back(*f);
    n.GetList(key, v.size(), v.data());
    for (size_t k = 0; k < v.size(); ++k) *fields[k] = v[k];
  };
  KeyTable::Writer write = [fields](YAML::Emitter& e) {
    e << YAML::Flow << YAML::BeginSeq;
    for (T* f : fields) e << *f;
    e << YAML::EndSeq;
  };
  return {std::move(read), std::move(write)};
}

}  // namespace

KeyTable& KeyTable::AddList(const std::string& path, std::vector<double*> fields) {
  auto [read, write] = ListEntry(std::move(fields));
  return AddCustom(path, std::move(read), std::move(write));
}

KeyTable& KeyTable::AddIntList(const std::string& path, std::vector<int*> fields) {
  auto [read, write] = ListEntry(std::move(fields));
  return AddCustom(path, std::move(read), std::move(write));
}

KeyTable& KeyTable::AddCustom(const std::string& path, Reader read, Writer write) {
  entries_.push_back({path, std::move(read), std::move(write)});
  return *this;
}

void KeyTable::Read(ConfigNode& root, bool whole_file) const {
  // One ConfigNode per map the table names, created in table order; each
  // records the keys read from it, so unknown ones can be rejected after.
  std::map<std::string, ConfigNode> maps;
  std::vector<std::string> order;
  auto map_of = [&](const std::vector<std::string>& parts, size_t depth) -> ConfigNode& {
    ConfigNode* node = &root;
    std::string prefix;
    for (size_t k = 0; k < depth; ++k) {
      const std::string next = prefix.empty() ? parts[k] : prefix + "." + parts[k];
      auto it = maps.find(next);
      if (it == maps.end()) {
        it = maps.emplace(next, node->Child(parts[k])).first;
        order.push_back(next);
      }
      node = &it->second;
      prefix = next;
    }
    return *node;
  };
  for (const Entry& e : entries_) {
    const std::vector<std::string> parts = Split(e.path);
    e.read(map_of(parts, parts.size() - 1), parts.back());
  }
  for (auto it = order.rbegin(); it != order.rend(); ++it) maps.at(*it).RejectUnknownKeys();
  if (whole_file) root.RejectUnknownKeys();
}

std::string KeyTable::ToYaml() const {
  YAML::Emitter e;
  e.SetDoublePrecision(12);
  e << YAML::BeginMap;
  std::vector<std::string> open;  // the maps currently open, outermost first
  for (const Entry& entry : entries_) {
    const std::vector<std::string> parts = Split(entry.path);
    size_t common = 0;
    while (common < open.size() && common + 1 < parts.size() && open[common] == parts[common]) ++common;
    for (size_t k = open.size(); k > common; --k) e << YAML::EndMap;
    open.resize(common);
    for (size_t k = common; k + 1 < parts.size(); ++k) {
      e << YAML::Key << parts[k] << YAML::Value << YAML::BeginMap;
      open.push_back(parts[k]);
    }
    e << YAML::Key << parts.back() << YAML::Value;
    entry.write(e);
  }
  for (size_t k = 0; k < open.size(); ++k) e << YAML::EndMap;
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

}  // namespace touchdown
