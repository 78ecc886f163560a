#pragma once
// The `pipeline:` config section (keys in README "Pipeline config"), shared
// by `touchdown replay --config` and touchdownd.

#include "daemon/config_node.h"
#include "daemon/pipeline.h"

namespace touchdown {

// Reads the section strictly (unknown keys and bad types are errors naming the key).
void ReadPipelineConfig(ConfigNode& root, PipelineOptions* o);
// A file with (at least) that section; other top-level sections are ignored. Not validated.
StatusOr<PipelineOptions> LoadPipelineConfig(const std::string& path, const PipelineOptions& defaults = {});

}  // namespace touchdown
