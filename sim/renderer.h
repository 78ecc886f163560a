#pragma once
// Renders a camera view of a World with exact per-pixel depth (DESIGN §4):
// each pixel's ray is intersected with the height field exactly, and the
// appearance is sampled with a filter matched to the pixel's ground
// footprint (trilinear mip-mapping), so the same ground looks the same from
// nearby viewpoints. Lambertian: appearance does not depend on view direction.
// A second image formation for judging the map on images it was not tuned
// on (issue 22's campaign): n x n rays per pixel box-averaged
// (`supersample`), the texture read unfiltered from its finest level
// (`texture_filter: bilinear`, aliasing where pixels are coarser than it),
// and a display gamma.

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "modules/common/camera.h"
#include "modules/common/pose.h"
#include "modules/common/status.h"
#include "sim/world.h"

namespace touchdown::sim {

struct ImageOptions {
  double noise_sigma = 1.0;        // additive Gaussian noise [grey levels, 8-bit units]
  double exposure_drift = 0.0;     // relative gain amplitude of a slow sinusoidal drift, [0, 0.5]
  double exposure_period_s = 30;   // period of that drift [s]
  double vignetting = 0.0;         // relative darkening at the image corners (cos^4-like), [0, 0.9]
  double gain = 1.0;               // appearance 1.0 maps to 255 * gain
  double blur_px = 0.5;            // optics blur: texture filtered over (1 + blur_px) pixel footprints, [0, 4]
  int bit_depth = 8;               // 8 or 16
  int supersample = 1;             // n x n rays per pixel, box-averaged, [1, 4]; depth stays the centre ray's
  std::string texture_filter = "trilinear";  // trilinear: mip level by footprint; bilinear: finest level only
  double gamma = 1.0;              // output = full scale x (linear intensity)^(1/gamma), [0.3, 3]
  int threads = 1;                 // rows split over threads; 0 = all cores
  Status Validate() const;
};

class Renderer {
 public:
  Renderer(const World& world, const PinholeCamera& camera, const ImageOptions& options);

  struct Output {
    cv::Mat image;          // CV_8UC1 or CV_16UC1
    cv::Mat depth;          // CV_32FC1, depth along the optical axis [m]; NaN where no ground
    int missed_pixels = 0;  // rays that left the world without hitting it
  };
  // `time_s` drives the exposure drift; `noise_seed` makes the noise repeatable.
  Output Render(const Rigid3d& world_from_cam, double time_s, uint64_t noise_seed) const;

 private:
  double Radiance(const Eigen::Vector3d& p, double t, const Eigen::Vector3d& dir) const;
  double Supersampled(int u, int v, size_t k, const Eigen::Matrix3d& R, const Eigen::Vector3d& c, float z_lo,
                      float z_hi) const;

  const World& world_;
  PinholeCamera camera_;
  ImageOptions options_;
  std::vector<Eigen::Vector3f> rays_;      // (x', y', 1) per pixel, distortion removed
  std::vector<float> vignette_;           // gain per pixel
  bool bilinear_ = false;                 // texture_filter == "bilinear"
  double inv_f_ = 0;                      // (1 + blur_px) / (fx x supersample): footprint per metre of range
};

}  // namespace touchdown::sim
