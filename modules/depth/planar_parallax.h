#pragma once
// Recursive Multi-Frame Planar Parallax for one reference image (DESIGN §5).
//
// For every reference pixel p it estimates gamma = h / z (h: height above
// the reference plane, z: depth in the reference camera) with the exact warp
//   p_i = pi(G_i p~ + gamma e_i),  G_i = K (R_i - T_i N^T / d) K^-1,  e_i = K T_i / d,
// linearised about the current estimate at each new frame, and keeps two
// numbers per pixel, the information A and linear term B of the quadratic
// cost A g^2 + 2 B g, summed over a small box window. Work per frame is
// proportional to its pixel count only.
//
// Frames must be distortion-free (undistort real images first); only K is used.

#include <array>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>

#include "modules/common/pose.h"
#include "modules/common/status.h"
#include "modules/common/terrain_points.h"
#include "modules/common/time.h"
#include "modules/depth/pose_refiner.h"
#include "modules/depth/reference_plane.h"

namespace touchdown::depth {

class PlanarParallax {
 public:
  struct Options {
    int window_radius = 2;           // box window of (2r+1)^2 pixels over which gamma is locally constant
    // A second, finer read-out of the same accumulated costs: each pixel's
    // quadratic cost (accumulated at the window estimate's linearisation
    // point) summed over a (2f+1)^2 window instead. The window estimate
    // sees the terrain through a (2r+1)-pixel box: from 115 m a 1.25 m,
    // 0.6 m rock came out at 0.31 m (issue 22's campaign, where such rocks
    // were most of the false-safe sites). The fine read-out resolves it
    // (2r+1)/(2f+1) times finer at sqrt of that squared times the noise;
    // the map's finest level fuses it (TerrainPoint::z_fine), its coarser
    // levels the window estimate. -1 = off.
    int fine_window_radius = 1;
    // The camera's blur as a Gaussian sigma in pixels (optics, focus and
    // motion during the exposure): with the read-out window and the pixel
    // it makes each point's resolution kernel (TerrainPoint::kernel_m),
    // which the landing test uses to refuse certifying what the map cannot
    // resolve. 1 px is typical of a machine-vision lens near the Nyquist
    // limit; measure it (slanted-edge MTF) and set it for your camera.
    double psf_sigma_px = 1.0;
    // Image gradient in J = grad I . dw/dgamma: the new frame's at w, the
    // reference's mapped through the local warp Jacobian, or their mean (ESM).
    enum class Gradient { kFrame, kReference, kEsm };
    Gradient gradient = Gradient::kEsm;
    double huber_k = 2.5;            // Huber threshold [residual sigmas]; larger residuals are down-weighted
    double gross_outlier_k = 15;     // residuals beyond this [residual sigmas] get no weight at all
    double noise_sigma = 0;          // image noise [grey levels, 8-bit units]; 0 = estimate from residuals
    double prior_information = 1.0;  // weak prior pulling gamma to 0 (the plane) [grey^2 per gamma^2]
    double min_valid_fraction = 0.05;  // a frame overlapping less of the reference is skipped
    // Initial search: before the first frame is folded in, each pixel's gamma
    // starts at the best of a sweep of hypotheses 1 px of parallax apart,
    // out to this many pixels from the plane (window SSD at half
    // resolution), where the plane itself plainly fails that frame. The
    // Gauss-Newton updates converge only within about a pixel, and a roof
    // 11 m up seen from 60 m is already 3 px off the plane in the first
    // frame; started on the plane it never recovers [px]. 0 = off.
    double initial_search_px = 12;
    // Scale each window's gamma variance by its a-posteriori variance
    // factor, max(1, its robust residuals' mean square / image noise's):
    // the errors image noise does not explain (interpolation, aliasing,
    // blur) widen the sigma where they occur (issue 22).
    bool residual_variance_factor = true;
    // Photometric model of each frame against the reference: gain and bias,
    // and with this on the lens's radial falloff too, V(rho) = 1 + a1 rho^2
    // + a2 rho^4 (rho: distance from the principal point over the corners'),
    // so a ground point keeps its radiance wherever it crosses the image.
    // Real lenses darken their corners by 10-50 %; unmodelled, that is a
    // gamma error as systematic as the texture (issue 22's campaign: pixels
    // within 1 sigma fell from 0.71 to 0.15 under 30 % vignetting).
    bool fit_vignetting = true;
    // A frame whose photometric fit says it is not this scene (a corrupt,
    // garbage or wrongly exposed frame that the capture gate let through)
    // is refused with nothing accumulated: its fitted gain outside
    // [1 / max_gain_ratio, max_gain_ratio], or its residual sigma over
    // max_sigma_ratio times the median of the reference's frames so far
    // (from its third frame). Folded in, one such frame would drag every
    // pixel's recursive estimate for the rest of the reference (issue 25:
    // one black frame left 0 of 692 blocks). 0 = off.
    double max_gain_ratio = 4.0;
    double max_sigma_ratio = 4.0;
    // Photometric refinement of a frame's pose against this reference's
    // plane plus current gamma (RefinePose; issue 21). Off: no pyramid is built.
    PoseRefiner::Options refine;
    int threads = 1;                 // rows split over threads; 0 = all cores
    Status Validate() const;
  };

  // Gates applied when the estimate is turned into points (DESIGN §5 outlier filter).
  struct FilterOptions {
    double max_rel_sigma = 0.01;       // variance gate: predicted sigma_z / z
    double max_residual_sigmas = 2.0;  // residual gate: RMS robust residual over all frames (window mean) / sigma
    double max_median_sigmas = 4.0;    // spatial consistency: |gamma - median3x3(gamma)| / sigma_gamma
    double min_parallax_deg = 0.5;     // minimum angle between reference and last ray
    double min_texture_snr = 4.0;      // texture gate: window gradient energy / noise-only energy
    // Discontinuity gate: a pixel whose window spans more relief than this
    // plus 4 of its sigma_z (gamma's range over the window's determined
    // pixels, as height) straddles an occlusion edge (a tree, a wall) where
    // one gamma per window fits neither side; it becomes an edge (obstacle
    // evidence, Estimate::edge) instead of a depth [m]. 0 = off.
    double max_window_relief_m = 1.0;
    Status Validate() const;
  };

  struct FrameStats {
    bool used = false;           // false: too little overlap (skipped, nothing accumulated)
    double valid_fraction = 0;   // reference pixels that warp inside the frame
    double residual_sigma = 0;   // robust sigma of this frame's residuals [grey levels]
    double gain = 1, bias = 0;   // photometric compensation I_r ~ gain * I_i * V(x_r) / V(x_i) + bias
    double vignetting_a1 = 0, vignetting_a2 = 0;  // V's coefficients as fitted on this frame (0 without fit_vignetting)
    double baseline_m = 0;       // distance from the reference camera
    std::string refused;         // non-empty: why the frame was refused (Options::max_gain_ratio, max_sigma_ratio)
  };

  PlanarParallax(const Eigen::Matrix3d& K, int width, int height, const Options& options);

  // Starts a new reference. Errors: wrong image size/type, non-finite pose, bad plane.
  Status Reset(const cv::Mat& reference_image, const Rigid3d& world_from_ref, const ReferencePlane& plane,
               Timestamp timestamp = {}, uint64_t sequence = 0);

  // Folds in one frame. Errors (nothing accumulated): wrong size/type,
  // non-finite pose, no reference. A frame with too little overlap is
  // skipped and reported in FrameStats.
  StatusOr<FrameStats> AddFrame(const cv::Mat& image, const Rigid3d& world_from_cam);

  // A frame's pose refined against this reference (Options::refine): the
  // stamp itself while the reference has folded fewer than
  // refine.min_frames frames (its gamma, from short baselines only, would
  // pass its errors on to the pose: each later frame follows it in
  // proportion to its baseline), or when the refinement falls back.
  // Errors: no reference, wrong image, non-finite pose.
  struct Refined {
    Rigid3d world_from_cam;
    PoseRefiner::Result result;
    double ms = 0;  // its cost
  };
  bool CanRefine() const;
  StatusOr<Refined> RefinePose(const cv::Mat& image, const Rigid3d& world_from_cam);

  int frames() const { return frames_; }
  double noise_sigma() const;  // the image-noise sigma in use [grey levels]
  double last_valid_fraction() const { return last_valid_fraction_; }
  double max_baseline_m() const { return max_baseline_m_; }
  // The median residual sigma of the frames folded in so far (0 before any).
  double typical_frame_sigma() const;
  // Until this reference has two frames of its own, frames are judged
  // against this sigma (Options::max_sigma_ratio): a previous reference's
  // typical_frame_sigma(), so that a young reference is protected too. 0 = none.
  void set_prior_frame_sigma(double sigma) { prior_frame_sigma_ = sigma; }
  const Rigid3d& world_from_ref() const { return world_from_ref_; }
  const ReferencePlane& plane() const { return plane_; }

  struct Estimate {
    cv::Mat gamma;        // CV_32F
    cv::Mat depth;        // CV_32F [m], NaN where unknown
    cv::Mat depth_sigma;  // CV_32F [m] predicted 1-sigma, NaN where unknown
    cv::Mat known;        // CV_8U, 255 where the filter passed
    cv::Mat edge;         // CV_8U, 255 where the window straddles a height discontinuity (depth NaN)
    // The fine read-out (Options::fine_window_radius) where `known`; NaN
    // elsewhere, and empty when it is off.
    cv::Mat depth_fine, depth_fine_sigma;
  };
  // Depth and its predicted sigma where every gate passes; unknown elsewhere.
  Estimate Current(const FilterOptions& filter) const;
  // CV_8U, 1 where the reference has texture enough for depth at all: the
  // window-mean squared gradient over what noise alone gives is at least
  // filter.min_texture_snr (Current's texture gate; eval depth's
  // "textured terrain").
  cv::Mat Textured(const FilterOptions& filter) const;
  // The known pixels as world points with vertical variance and appearance,
  // plus the edge pixels as obstacle evidence (TerrainPoint::edge).
  PointBatch Points(const FilterOptions& filter) const;

 private:
  Eigen::Matrix3d K_, K_inv_;
  int width_, height_;
  Options options_;
  cv::Mat ref_;          // CV_32F reference intensities
  cv::Mat ref_gx_, ref_gy_;  // its gradient
  // Per-pixel sums over frames (the reference is frame 0 with J = 0) of
  // rho, rho J, rho J^2, rho y, rho J y with y = gain I_i(w) + bias - I_r - J gamma_bar:
  // the recursive cost with each pixel's true intensity eliminated.
  cv::Mat sw_, sj_, sjj_, sy_, sjy_;
  cv::Mat A_;            // window-summed information (centred), for the variance
  cv::Mat gamma_;        // current estimate
  cv::Mat sr2_;          // per-pixel sum over frames of rho * r^2 (after each update)
  // Per-frame scratch, kept so frames do not allocate (page faults cost more than the maths).
  struct Scratch {
    cv::Mat img, a, b, rho, box_b;
    std::vector<std::array<float, 4>> quad;
    std::vector<float> iw, jraw, r, row_blocks;
    std::vector<uint8_t> valid;
  };
  Scratch scratch_;
  // Sets gamma_ from the initial search against the first frame (scratch_.img).
  void InitialSearch(const Eigen::Matrix3d& G, const Eigen::Vector3d& e, int threads);
  void FineReadout(Estimate& est, double sigma_w, const std::function<double(float)>& variance_factor,
                   const cv::Mat& mean_r2) const;
  // AddFrame's steps, each over the whole image (rows in parallel).
  struct SampleSums {
    double n = 0, x = 0, y = 0;  // valid pixels; sums of their frame samples and reference intensities
  };
  SampleSums WarpAndSample(const Eigen::Matrix3d& G, const Eigen::Vector3d& e, int threads);
  // Means of the frame samples (x) and reference intensities (y) over each
  // kGainBlock square at least 90 % valid, with the square's centre (u, v).
  struct BlockMean {
    double x, y, u, v;
  };
  std::vector<BlockMean> BlockMeans() const;
  void FitGainBias(const SampleSums& tot, double* gain, double* bias) const;
  // Gain, bias and V's coefficients (from vignetting_, the last frame's) by
  // robust Gauss-Newton on the block means, each block's frame position
  // taken through the plane's homography G; false (nothing changed) when
  // the blocks do not determine them.
  bool FitPhotometric(const Eigen::Matrix3d& G, double* gain, double* bias);
  // Multiplies every valid pixel's frame sample and J by V(x_r) / V(G x_r).
  void ApplyVignetting(const Eigen::Matrix3d& G, int threads);
  double Rho2(double u, double v) const;  // squared normalised radius of a pixel position
  double ResidualSigma(float gain, float bias, int threads) const;
  void FoldAndUpdate(float gain, float bias, float huber, float gross, int threads);
  PoseRefiner refiner_;
  Rigid3d world_from_ref_, world_from_last_;
  ReferencePlane plane_;
  Timestamp timestamp_;
  uint64_t sequence_ = 0;
  int frames_ = 0;
  double sigma2_sum_ = 0;  // sum over frames of the image-noise variance estimate
  std::vector<double> frame_sigmas_;  // residual sigma of each frame folded in
  double prior_frame_sigma_ = 0;
  double full_scale_ = 255;
  Eigen::Vector2d vignetting_ = Eigen::Vector2d::Zero();  // (a1, a2), carried from frame to frame and reference to reference
  double inv_corner2_ = 1;  // 1 / (squared distance from the principal point to the farthest corner)
  double last_valid_fraction_ = 0, max_baseline_m_ = 0;
  bool have_reference_ = false;
};

}  // namespace touchdown::depth
