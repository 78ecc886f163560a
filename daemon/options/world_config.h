#pragma once
// World YAML (config/worlds/*.yaml; keys in README "World YAML") <-> sim::RenderJob.

#include <string>

#include "modules/common/status.h"
#include "sim/render_sequence.h"

namespace touchdown {

// Reads `path` strictly (unknown keys and bad types are errors naming the key)
// into a job; relative DEM/ortho paths are resolved against the YAML's folder.
StatusOr<sim::RenderJob> LoadRenderJob(const std::string& path);

// The effective job as YAML (what the sequence's world.yaml records).
std::string RenderJobToYaml(const sim::RenderJob& job);

}  // namespace touchdown
