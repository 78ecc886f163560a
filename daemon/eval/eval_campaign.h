#pragma once
// `touchdown eval campaign` (issue 22): the map judged over many worlds it
// was not tuned on. Each world is drawn from the campaign's seed (terrain,
// obstacles, texture, sun, altitude, speed, image formation, renderer),
// rendered, run through `eval depth` and `eval landing` (with truth poses
// or the window stamps of `eval motion`), and pooled: false-safe over every
// candidate, recall, depth sigma calibration and the normalised site errors.

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "modules/common/geodesy.h"
#include "modules/common/status.h"
#include "sim/render_sequence.h"

namespace touchdown {

// A real DEM the campaign draws worlds on: PATH, or PATH@LAT,LON for the
// centre of its worlds (default: the raster's centre; needed for a projected CRS).
struct CampaignDem {
  std::string path;
  bool has_centre = false;
  double lat_deg = 0, lon_deg = 0;
};
StatusOr<CampaignDem> ParseCampaignDem(const std::string& spec);

struct EvalCampaignOptions {
  std::string out_dir = "eval-campaign";
  int worlds = 30;
  int first = 0;                  // index of the first world (with --worlds 1: reproduces one world)
  uint64_t seed = 1;
  std::string poses = "truth";    // truth, or window (eval motion's window stamps)
  int frames = 80;                // per world
  std::vector<CampaignDem> dems;  // every 6th world (indices 5, 11, ...) draws one in turn; none: all procedural
  int max_redraws = 4;            // a world that cannot be rendered is redrawn this often, then reported failed
  bool keep_sequences = false;    // otherwise each world's frames and truth depth are deleted once judged
  Status Validate() const;
};

// One drawn world: the render job (its YAML is the world's record) and the
// reference geometry its altitude, speed and frame rate call for.
struct CampaignWorld {
  sim::RenderJob job;
  int frames_per_reference = 40;
  int reference_stride = 20;
  std::string kind;      // "procedural" or "dem"
  std::string summary;   // one line: what was drawn
};
// World `index` of campaign `seed`, draw `attempt` (0 first, then redraws).
StatusOr<CampaignWorld> DrawCampaignWorld(uint64_t seed, int index, int attempt, int frames,
                                          const std::vector<CampaignDem>& dems);

// Writes DIR/campaign.json (pooled), DIR/worlds.csv, DIR/worst_sites.csv,
// DIR/reliability.png, DIR/slope_err_sigmas.png and DIR/worlds/NNN/ (world.yaml and
// the evals' outputs). progress(done, total) per world; `log` gets a line per world.
Status RunEvalCampaign(const EvalCampaignOptions& options, const std::function<void(int, int)>& progress,
                       const std::function<void(const std::string&)>& log);

}  // namespace touchdown
