#pragma once
// The `pipeline:` config section (keys in README "Pipeline config"), shared
// by `touchdown replay --config` and touchdownd.

#include <string>

#include "daemon/options/key_table.h"
#include "daemon/pipeline/pipeline.h"

namespace touchdown {

// The section's keys ("pipeline.poses", ...) bound to `o`, into `t`.
void BindPipelineKeys(KeyTable& t, PipelineOptions* o);
// A file with (at least) that section; other top-level sections are ignored.
// Unknown keys and bad types in it are errors naming the key. Not validated.
StatusOr<PipelineOptions> LoadPipelineConfig(const std::string& path, const PipelineOptions& defaults = {});

}  // namespace touchdown
