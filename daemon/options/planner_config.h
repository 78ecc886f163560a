#pragma once
// The `planner:` and `link:` config sections (keys in README "Planner and
// link config"), shared by `touchdown planner` and touchdownd.

#include <string>

#include "daemon/options/key_table.h"
#include "daemon/pipeline/planner_stage.h"

namespace touchdown {

// Both sections' keys bound to `o`, into `t`.
void BindPlannerStageKeys(KeyTable& t, PlannerStageOptions* o);
// A file with (at least) those sections; other top-level sections are
// ignored. Unknown keys and bad types are errors naming the key; not
// validated (Validate() is).
StatusOr<PlannerStageOptions> LoadPlannerStageConfig(const std::string& path);

}  // namespace touchdown
