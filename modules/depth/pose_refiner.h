#pragma once
// Photometric refinement of a frame's pose relative to its RMFPP reference
// (issue 21; DESIGN §5 "pose refinement").
//
// The stamp's relative pose (GPS/INS plus tracks) is off by a few hundredths
// of a degree, which from 100 m is most of a pixel: as much image motion as a
// metre of relief, and it differs from frame to frame, so the per-pixel
// recursion cannot tell it from parallax. The images fix it far better: a
// few thousand strongly textured reference pixels, each warped into the
// frame through the reference plane plus its current gamma,
//   p_i = pi(K (R X + s T)),  X = K^-1 p,  s = (gamma - N^T X) / d,
// are aligned by damped Gauss-Newton on (R, T, gain, bias), coarse to fine
// over an image pyramid, with Huber weights and the stamp as a Gaussian
// prior (which holds the directions the images leave open: the
// rotation/translation trade of a narrow field of view, and the shift along
// the baseline, which one frame cannot tell from an offset of gamma). A refinement
// that does not converge, leaves the images worse aligned than the stamp, or
// moves further from it than the prior allows is not used: the stamp stands
// and the reason is reported.

#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "modules/common/pose.h"
#include "modules/common/status.h"
#include "modules/depth/reference_plane.h"

namespace touchdown::depth {

// The lens's radial falloff V(rho^2) = 1 + a1 rho^2 + a2 rho^4, rho^2 the
// squared distance from the principal point times inv_corner2 (as
// PlanarParallax fits it).
struct Falloff {
  double a1 = 0, a2 = 0;
  double cx = 0, cy = 0, inv_corner2 = 1;
  double At(double u, double v) const {
    const double du = u - cx, dv = v - cy, r2 = (du * du + dv * dv) * inv_corner2;
    return 1 + a1 * r2 + a2 * r2 * r2;
  }
};

class PoseRefiner {
 public:
  struct Options {
    // Off by default: on the own stamps it certifies 10x the sites (seq120:
    // 4 -> 38 candidates) but costs truth-posed maps recall (181 -> 69; see
    // README "Pose refinement"; issue 21).
    bool enabled = false;
    int levels = 3;                    // pyramid levels (1 = full resolution only)
    int points = 3000;                 // reference pixels at full resolution; a quarter as many per level coarser
    int max_iterations = 10;           // Gauss-Newton iterations per level
    double prior_rotation_deg = 0.05;  // the stamp's relative-pose sigma, per axis
    double prior_translation_m = 0.1;
    double huber_k = 1.5;              // Huber threshold [residual sigmas]
    double max_correction_sigmas = 6;  // larger corrections (Mahalanobis, under the prior) keep the stamp
    int min_points = 150;              // fewer reference pixels inside the frame keep the stamp
    int min_frames = 5;                // a reference refines frames once it has folded this many
    // Leave the pose's along-baseline image shift (rotation about the
    // image-plane axis across the baseline, translation along it) at the
    // stamp. One frame's images cannot tell it from an offset of the
    // reference's gamma; refined, every frame follows gamma's early error
    // and the error grows with the baseline (on a clean flight the warp
    // drifted 0.5 px by frame 40; held, it stays under 0.04 px).
    bool hold_along_baseline = true;
    Status Validate() const;
  };

  struct Result {
    RelativeMotion motion;      // cam_from_ref: the refined one, or the stamp's when !refined
    bool refined = false;
    std::string fallback;       // why the stamp was kept (empty when refined)
    double rotation_deg = 0;    // size of the correction
    double translation_m = 0;
    double mahalanobis = 0;     // the correction under the prior [sigmas]
    int points = 0;             // reference pixels used at full resolution
    int iterations = 0;         // over all levels
    double sigma_before = 0;    // robust residual sigma at full resolution, at the stamp and refined [grey]
    double sigma_after = 0;
    double gain = 1, bias = 0;  // photometric fit I_r ~ gain * I_i * V(p_r) / V(p_i) + bias
  };

  PoseRefiner(const Eigen::Matrix3d& K, int width, int height, const Options& options);

  // Builds the reference's pyramid and picks its pixels (CV_32F, full size).
  void SetReference(const cv::Mat& reference);
  // `frame`: CV_32F, full size. `gamma`: the reference's current per-pixel
  // estimate (CV_32F, full size; zeros = the plane). Never returns a
  // non-finite motion.
  Result Refine(const cv::Mat& frame, const RelativeMotion& stamp, const cv::Mat& gamma, const ReferencePlane& plane,
                const Falloff& falloff) const;

 private:
  struct Point {
    Eigen::Vector3d X;  // its ray, K^-1 (u0, v0, 1)
    double u0, v0;      // full-resolution position
    float intensity;    // reference intensity at its level
    int gamma_index;    // the full-resolution pixel whose gamma it takes
  };
  struct Level {
    cv::Mat image;  // reference at this level
    Eigen::Matrix3d K;     // intrinsics at this level
    double scale;          // full-resolution p = scale * p_l
    std::vector<Point> points;
  };
  Eigen::Matrix3d K_;
  int width_, height_;
  Options options_;
  std::vector<Level> levels_;
};

}  // namespace touchdown::depth
