#include "map/batch_alignment.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "modules/common/pose.h"
#include "modules/common/stats.h"

namespace touchdown::map {
namespace {

// One overlapped cell: its centre relative to the batch centroid, the batch's
// mean height minus the map's, and that difference's variance.
struct CellResidual {
  double dx, dy, r, var;
};

}  // namespace

Status AlignmentOptions::Validate() const {
  if (level < 0 || level >= kLevels) return Status::Error("align.level must be in [0, " + std::to_string(kLevels - 1) + "]" + Got(level));
  if (min_cells < 3) return Status::Error("align.min_cells must be >= 3" + Got(min_cells));
  struct Ranged {
    const char* name;
    double v, max;
  };
  for (const Ranged& k : {Ranged{"prior_offset_sigma_m", prior_offset_sigma_m, 1000}, Ranged{"prior_tilt_sigma_deg", prior_tilt_sigma_deg, 45},
                          Ranged{"max_offset_m", max_offset_m, 1000}, Ranged{"max_tilt_deg", max_tilt_deg, 45}, Ranged{"huber_k", huber_k, 100},
                          Ranged{"tilt_sigma_prior_deg", tilt_sigma_prior_deg, 10}}) {
    TD_RETURN_IF_ERROR(InRange(std::string("align.") + k.name, k.v, 0, k.max));
  }
  if (!(share > 0 && share <= 1)) return Status::Error("align.share must be in (0, 1]" + Got(share));
  if (!(max_tilt_deg < 45)) return Status::Error("align.max_tilt_deg must be < 45" + Got(max_tilt_deg));
  return Status::Ok();
}

double Alignment::tilt_deg() const { return std::atan(gradient.norm()) / kRadPerDeg; }

Alignment FitAlignment(const ElevationMap& map, const PointBatch& batch, const AlignmentOptions& o) {
  Alignment a;
  if (!o.enabled) return a;
  a.outcome = Alignment::Outcome::kTooLittleOverlap;
  // The batch's weighted mean height per cell of the compared level (a global grid, as the map's cells are).
  const double cs = map.options().cell_size_m[o.level];
  struct Acc {
    double w = 0, wz = 0;
  };
  std::unordered_map<uint64_t, Acc> cells;
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  double n = 0;
  for (const TerrainPoint& p : batch.points) {
    if (p.edge || !(p.var_z > 0) || !p.xyz.allFinite() || !std::isfinite(p.var_z)) continue;
    const int64_t i = static_cast<int64_t>(std::floor(p.xyz.x() / cs)), j = static_cast<int64_t>(std::floor(p.xyz.y() / cs));
    Acc& c = cells[(static_cast<uint64_t>(static_cast<uint32_t>(i)) << 32) | static_cast<uint32_t>(j)];
    const double w = 1.0 / p.var_z;
    c.w += w;
    c.wz += w * p.xyz.z();
    centroid += p.xyz.head<2>().cast<double>();
    n += 1;
  }
  if (n == 0) return a;
  a.centre = centroid / n;
  std::vector<CellResidual> res;
  res.reserve(cells.size());
  for (const auto& [key, c] : cells) {
    const double x = (static_cast<double>(static_cast<int32_t>(key >> 32)) + 0.5) * cs;
    const double y = (static_cast<double>(static_cast<int32_t>(key & 0xffffffffu)) + 0.5) * cs;
    const ElevationMap::CellValue m = map.Cell(x, y, o.level);
    if (!m.known) continue;
    res.push_back({x - a.centre.x(), y - a.centre.y(), c.wz / c.w - m.z, 1.0 / c.w + m.var});
  }
  a.cells = static_cast<int>(res.size());
  if (a.cells < o.min_cells) return a;

  // Iteratively reweighted least squares with priors: normal matrix
  // H = sum w_i J_i J_i^T + Lambda, J_i = (1, dx, dy), over the first `dims`
  // unknowns (1: the offset alone; 3: offset and tilt).
  Eigen::Matrix3d prior = Eigen::Matrix3d::Zero();
  prior(0, 0) = 1.0 / (o.prior_offset_sigma_m * o.prior_offset_sigma_m);
  const double tilt_sigma = std::tan(o.prior_tilt_sigma_deg * kRadPerDeg);
  prior(1, 1) = prior(2, 2) = 1.0 / (tilt_sigma * tilt_sigma);
  struct Fit {
    Eigen::Vector3d x = Eigen::Vector3d::Zero();
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  };
  auto fit = [&](int dims) {
    Fit f;
    Eigen::Vector3d& x = f.x;
    // The cell variances are the batches' own claims; the scatter of the
    // normalised residuals about the fit (robust, at least 1) scales them.
    Eigen::MatrixXd H = prior.topLeftCorner(dims, dims);
    for (int iter = 0; iter < 6; ++iter) {
      std::vector<double> z;
      z.reserve(res.size());
      for (const CellResidual& c : res) z.push_back(std::abs(c.r - (x(0) + x(1) * c.dx + x(2) * c.dy)) / std::sqrt(c.var));
      const double scale = std::max(1.0, 1.4826 * Median(z));
      H = prior.topLeftCorner(dims, dims);
      Eigen::VectorXd g = Eigen::VectorXd::Zero(dims);
      for (size_t i = 0; i < res.size(); ++i) {
        const CellResidual& c = res[i];
        const double u = z[i] / scale;
        const double w = (u <= o.huber_k ? 1.0 : o.huber_k / u) / (scale * scale * c.var);
        const Eigen::Vector3d J3(1, c.dx, c.dy);
        const Eigen::VectorXd J = J3.head(dims);
        H += w * J * J.transpose();
        g += w * J * c.r;
      }
      x.head(dims) = H.ldlt().solve(g);
    }
    f.cov.topLeftCorner(dims, dims) = H.inverse();
    return f;
  };
  // The full fit always: its tilt is what refuses an implausible batch.
  const Fit full = fit(3);
  const Fit used = o.fit_tilt ? full : fit(1);
  const Eigen::Vector3d& x = used.x;
  a.correction = x;
  a.covariance = used.cov;
  a.gradient = full.x.tail<2>();
  a.residual_sigma_m = 0;
  {
    std::vector<double> r;
    r.reserve(res.size());
    for (const CellResidual& c : res) r.push_back(std::abs(c.r - (x(0) + x(1) * c.dx + x(2) * c.dy)));
    a.residual_sigma_m = 1.4826 * Median(r);
  }
  if (!x.allFinite() || !a.covariance.allFinite() || !full.x.allFinite()) {
    a.outcome = Alignment::Outcome::kRefused;
    a.why = "the fit is not finite";
    a.correction.setZero();
    a.gradient.setZero();
    return a;
  }
  if (std::abs(x(0)) > o.max_offset_m) {
    a.outcome = Alignment::Outcome::kRefused;
    a.why = "height offset " + std::to_string(x(0)) + " m against the map (max " + std::to_string(o.max_offset_m) + ")";
    return a;
  }
  if (a.tilt_deg() > o.max_tilt_deg) {
    a.outcome = Alignment::Outcome::kRefused;
    a.why = "tilt " + std::to_string(a.tilt_deg()) + " deg against the map (max " + std::to_string(o.max_tilt_deg) + ")";
    return a;
  }
  a.outcome = Alignment::Outcome::kAligned;
  a.share = o.share;
  return a;
}

void ApplyAlignment(const Alignment& a, PointBatch* batch) {
  if (a.outcome != Alignment::Outcome::kAligned) return;
  for (TerrainPoint& p : batch->points) {
    if (!p.xyz.allFinite()) continue;  // the map rejects and counts it
    const Eigen::Vector3d J(1, p.xyz.x() - a.centre.x(), p.xyz.y() - a.centre.y());
    const float dz = static_cast<float>(a.share * a.correction.dot(J));
    const float var = static_cast<float>(a.share * a.share * J.dot(a.covariance * J));
    p.xyz.z() -= dz;
    if (!p.edge) p.var_z += var;
    // The finest level fuses the fine read-out's height (TerrainPoint::z_fine): it is the same
    // surface from the same stamp, so it moves with it.
    if (p.var_z_fine > 0) {
      p.z_fine -= dz;
      if (!p.edge) p.var_z_fine += var;
    }
  }
}

void AlignmentCounters::Count(const Alignment& a) {
  switch (a.outcome) {
    case Alignment::Outcome::kAligned:
      ++aligned;
      sum_abs_offset_m += std::abs(a.correction(0));  // the discrepancy found (share x it was removed)
      max_abs_offset_m = std::max(max_abs_offset_m, std::abs(a.correction(0)));
      max_tilt_deg = std::max(max_tilt_deg, a.tilt_deg());
      sum_tilt_var += a.share * a.gradient.squaredNorm() / 2;
      break;
    case Alignment::Outcome::kTooLittleOverlap:
      ++too_little_overlap;
      break;
    case Alignment::Outcome::kRefused:
      ++refused;
      break;
    case Alignment::Outcome::kOff:
      break;
  }
}

double AlignmentCounters::tilt_sigma_deg(const AlignmentOptions& o) const {
  const double prior = std::tan(o.tilt_sigma_prior_deg * kRadPerDeg);
  const double var = (prior * prior + sum_tilt_var) / (1.0 + static_cast<double>(aligned));
  return std::atan(std::sqrt(var)) / kRadPerDeg;
}

}  // namespace touchdown::map
