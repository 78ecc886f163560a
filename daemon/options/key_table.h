#pragma once
// One table per config section: each key is written once, bound to the
// field it sets, and that one entry drives reading (strictly, through
// ConfigNode: unknown keys and bad types are errors naming the key path),
// writing the effective config back as YAML (a sequence's world.yaml,
// `touchdownd --check-config`).
//
//   KeyTable t;
//   t.Add("flight.speed_mps", &job.flight.speed_mps);
//   t.Read(root);            // every map the table names rejects unknown keys
//   std::string y = t.ToYaml();

#include <cstdint>
#include <functional>
#include <string>
#include <variant>
#include <vector>

#include "daemon/options/config_node.h"

namespace YAML {
class Emitter;
}

namespace touchdown {

class KeyTable {
 public:
  using Field = std::variant<double*, int*, uint64_t*, bool*, std::string*>;
  // A custom key: how to read it from its parent map, how to write its value.
  using Reader = std::function<void(ConfigNode& parent, const std::string& key)>;
  using Writer = std::function<void(YAML::Emitter& e)>;

  // A scalar key ("a.b.c") bound to a field.
  KeyTable& Add(const std::string& path, Field field);
  // A fixed-length list of numbers bound to fields.
  KeyTable& AddList(const std::string& path, std::vector<double*> fields);
  KeyTable& AddIntList(const std::string& path, std::vector<int*> fields);
  // A key with its own conversion (units, enums, optional values).
  KeyTable& AddCustom(const std::string& path, Reader read, Writer write);

  // Reads every key present under `root` (absent keys leave their field as it
  // is), then rejects unknown keys in every map the table names and, unless
  // the file holds other sections too (`whole_file` false), at the root.
  void Read(ConfigNode& root, bool whole_file = true) const;
  // The bound values as a YAML document, maps nested in the table's order.
  std::string ToYaml() const;

 private:
  struct Entry {
    std::string path;
    Reader read;
    Writer write;
  };
  std::vector<Entry> entries_;
};

}  // namespace touchdown
