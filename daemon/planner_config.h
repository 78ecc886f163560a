#pragma once
// The `planner:` and `link:` config sections (keys in README "Planner and
// link config"), shared by `touchdown planner` and touchdownd.

#include <string>

#include "daemon/config_node.h"
#include "daemon/planner_stage.h"

namespace touchdown {

// Reads both sections strictly (unknown keys and bad types are errors naming
// the key); other top-level sections are left to their readers.
void ReadPlannerStageConfig(ConfigNode& root, PlannerStageOptions* o);
// A file with (at least) those sections; not validated (Validate() is).
StatusOr<PlannerStageOptions> LoadPlannerStageConfig(const std::string& path);

}  // namespace touchdown
