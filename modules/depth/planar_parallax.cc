#include "modules/depth/planar_parallax.h"

#include <emmintrin.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <vector>

#include "modules/common/stats.h"
#include "modules/common/image.h"
#include "modules/common/parallel.h"

namespace touchdown::depth {
namespace {

// Noise of a bilinearly interpolated pixel relative to a raw one: the mean of
// ((1-a)^2 + a^2)((1-b)^2 + b^2) over uniform sub-pixel offsets = (2/3)^2.
constexpr double kInterpolatedNoise = 4.0 / 9.0;

// Side of the square blocks whose means fit each frame's gain and bias.
constexpr int kGainBlock = 16;

// Robust sigma (1.4826 * median |r|) from a histogram of |r| in 1/16 grey-level bins.
double RobustSigma(const std::vector<uint32_t>& hist, uint64_t count) {
  if (count == 0) return 0;
  uint64_t acc = 0;
  for (size_t b = 0; b < hist.size(); ++b) {
    acc += hist[b];
    if (2 * acc >= count) return 1.4826 * (b + 0.5) / 16.0;
  }
  return 1.4826 * hist.size() / 16.0;
}

// One row of the exact warp w = pi(G p + gamma e), its validity (1/0),
// dw/dgamma and J = grad_p I_r (dw/dp)^-1 . dw/dgamma. The warp Jacobian dw/dp varies
// slowly, so its inverse is taken once per 16-pixel segment (at the
// segment's centre); the per-pixel loop is straight-line float code over
// restrict pointers, so the compiler vectorises it.
template <bool kStoreDw>  // dw/dgamma is wanted only by the frame-gradient gathers
void WarpRow(const float* __restrict gam, const float* __restrict rgx, const float* __restrict rgy, int w, float fv,
             const float* G, const float* e, float wmax, float hmax, float* __restrict wxs, float* __restrict wys,
             float* __restrict ok_out, float* __restrict j_out, float* __restrict dwx_out, float* __restrict dwy_out) {
  const float g00 = G[0], g01 = G[1], g02 = G[2], g10 = G[3], g11 = G[4], g12 = G[5], g20 = G[6], g21 = G[7], g22 = G[8];
  const float ex = e[0], ey = e[1], ez = e[2];
  const float bx = g01 * fv + g02, by = g11 * fv + g12, bz = g21 * fv + g22;
  constexpr int kSeg = 16;
  for (int u0 = 0; u0 < w; u0 += kSeg) {
    const int u1 = std::min(w, u0 + kSeg);
    // (dw/dp)^-1 at the segment centre: dw/dp = (G_xy - w G_z) / q_z.
    const int uc = (u0 + u1) / 2;
    const float fc = static_cast<float>(uc), gc = gam[uc];
    const float qzc = g20 * fc + bz + gc * ez;
    const float izc = 1.0f / (std::abs(qzc) > 1e-6f ? qzc : 1.0f);
    const float wxc = (g00 * fc + bx + gc * ex) * izc, wyc = (g10 * fc + by + gc * ey) * izc;
    const float a11 = (g00 - wxc * g20) * izc, a12 = (g01 - wxc * g21) * izc;
    const float a21 = (g10 - wyc * g20) * izc, a22 = (g11 - wyc * g21) * izc;
    const float det = a11 * a22 - a12 * a21;
    const float seg_ok = std::abs(det) > 1e-6f ? 1.0f : 0.0f;
    const float inv = seg_ok / (seg_ok > 0 ? det : 1.0f);
    const float m11 = a22 * inv, m12 = -a12 * inv, m21 = -a21 * inv, m22 = a11 * inv;  // (dw/dp)^-1
    for (int u = u0; u < u1; ++u) {
      const float fu = static_cast<float>(u), g = gam[u];
      const float qx = g00 * fu + bx + g * ex;
      const float qy = g10 * fu + by + g * ey;
      const float qz = g20 * fu + bz + g * ez;
      const float front = qz > 1e-6f ? 1.0f : 0.0f;
      const float iz = 1.0f / (front * qz + (1.0f - front));
      const float wx = qx * iz, wy = qy * iz;
      const float ok = seg_ok * front * (wx >= 0.0f ? 1.0f : 0.0f) * (wy >= 0.0f ? 1.0f : 0.0f) *
                       (wx < wmax ? 1.0f : 0.0f) * (wy < hmax ? 1.0f : 0.0f);
      const float dwx = (ex - wx * ez) * iz, dwy = (ey - wy * ez) * iz;
      // grad_w I = grad_p I_r (dw/dp)^-1 (row vector times matrix).
      const float rx = rgx[u] * m11 + rgy[u] * m21, ry = rgx[u] * m12 + rgy[u] * m22;
      j_out[u] = (rx * dwx + ry * dwy) * ok;
      if constexpr (kStoreDw) {
        dwx_out[u] = dwx * ok;
        dwy_out[u] = dwy * ok;
      }
      wxs[u] = wx * ok;
      wys[u] = wy * ok;
      ok_out[u] = ok;
    }
  }
}

// Unnormalised (2r+1)^2 box sums of two images at once, zero outside
// (vertical sums into a row buffer, then horizontal; vectorises).
void BoxSum2(const cv::Mat& a, const cv::Mat& b, int r, cv::Mat* out_a, cv::Mat* out_b) {
  const int w = a.cols, h = a.rows;
  out_a->create(h, w, CV_32F);
  out_b->create(h, w, CV_32F);
  std::vector<float> ca(w + 2 * r, 0.0f), cb(w + 2 * r, 0.0f);
  float* __restrict pa = ca.data() + r;
  float* __restrict pb = cb.data() + r;
  // Column sums over rows [v - r, v + r], kept running: the row entering is
  // added, the row leaving subtracted (exact enough in float: the sums are
  // recomputed from scratch every 64 rows).
  auto add_row = [&](int vv, float sign) {
    if (vv < 0 || vv >= h) return;
    const float* __restrict ra = a.ptr<float>(vv);
    const float* __restrict rb = b.ptr<float>(vv);
    for (int u = 0; u < w; ++u) {
      pa[u] += sign * ra[u];
      pb[u] += sign * rb[u];
    }
  };
  for (int v = 0; v < h; ++v) {
    if (v % 64 == 0) {
      for (int u = 0; u < w; ++u) pa[u] = pb[u] = 0.0f;
      for (int d = -r; d <= r; ++d) add_row(v + d, 1.0f);
    } else {
      add_row(v + r, 1.0f);
      add_row(v - r - 1, -1.0f);
    }
    float* __restrict oa = out_a->ptr<float>(v);
    float* __restrict ob = out_b->ptr<float>(v);
    switch (r) {  // fixed radii unrolled so the horizontal pass vectorises
      case 1:
        for (int u = 0; u < w; ++u) {
          oa[u] = pa[u - 1] + pa[u] + pa[u + 1];
          ob[u] = pb[u - 1] + pb[u] + pb[u + 1];
        }
        break;
      case 2:
        for (int u = 0; u < w; ++u) {
          oa[u] = pa[u - 2] + pa[u - 1] + pa[u] + pa[u + 1] + pa[u + 2];
          ob[u] = pb[u - 2] + pb[u - 1] + pb[u] + pb[u + 1] + pb[u + 2];
        }
        break;
      default:
        for (int u = 0; u < w; ++u) {
          float sa = 0, sb = 0;
          for (int d = -r; d <= r; ++d) {
            sa += pa[u + d];
            sb += pb[u + d];
          }
          oa[u] = sa;
          ob[u] = sb;
        }
    }
  }
}

// Pass 2 of one row: the frame folded into the per-pixel sums (robust
// weights from the residual against the current intensity estimate), and
// the centred information a and linear term b. Straight-line code over
// restrict pointers so it vectorises (a lambda's captures did not).
void FoldRow(int w, float gain, float bias, float huber, float gross, const uint8_t* __restrict val, const float* __restrict ref,
             const float* __restrict gam, const float* __restrict iwr, float* __restrict jr, float* __restrict rr,
             float* __restrict psw, float* __restrict psj, float* __restrict psjj, float* __restrict psy, float* __restrict psjy,
             float* __restrict pa, float* __restrict pb, float* __restrict pr) {
  for (int u = 0; u < w; ++u) {
    const float ok = static_cast<float>(val[u]);
    // Residual against the current estimate of the pixel's intensity (before this frame).
    const float mu = ref[u] + (psy[u] + psj[u] * gam[u]) / psw[u];
    rr[u] = (gain * iwr[u] + bias - mu) * ok;
    const float J = gain * jr[u];
    // Huber, and gross outliers (occluders, moving objects) rejected outright.
    const float ar = std::abs(rr[u]);
    const float hw = huber / std::max(ar, huber);  // 1 inside the Huber threshold, huber/|r| beyond
    const float rho = ok * (ar <= gross ? hw : 0.0f);
    const float y = gain * iwr[u] + bias - ref[u] - J * gam[u];
    psw[u] += rho;
    psj[u] += rho * J;
    psjj[u] += rho * J * J;
    psy[u] += rho * y;
    psjy[u] += rho * J * y;
    jr[u] = J;
    pr[u] = rho;  // kept for the post-update residual below
    const float inv_sw = 1.0f / psw[u];
    pa[u] = psjj[u] - psj[u] * psj[u] * inv_sw;
    pb[u] = psjy[u] - psj[u] * psy[u] * inv_sw;
  }
}

// The Gauss-Newton update gamma = -B / A of one row and this frame's robust
// squared residual after it (vectorises; see FoldRow).
void UpdateRow(int w, float prior, const float* __restrict pA, const float* __restrict pB, const float* __restrict rho,
               const float* __restrict rr, const float* __restrict jr, float* __restrict gam, float* __restrict pp) {
  for (int u = 0; u < w; ++u) {
    const float info = pA[u] + prior;
    const float q = -pB[u] / std::max(info, 1e-30f);
    const float g_new = (info > 0.0f) & (std::abs(q) < 1e30f) ? q : 0.0f;  // NaN fails the compare
    const float res = rr[u] + jr[u] * (g_new - gam[u]);  // r = 0 and J = 0 where invalid
    pp[u] += rho[u] * res * res;  // accumulated robust squared residual
    gam[u] = g_new;
  }
}

// Horizontal sum of four lanes.
inline float HSum(__m128 x) {
  alignas(16) float l[4];
  _mm_store_ps(l, x);
  return (l[0] + l[1]) + (l[2] + l[3]);
}

// The end of one 16-pixel block of a gather row: its (sample, reference,
// count) sums for the gain/bias fit, and the row totals.
inline void EndBlock(__m128 vx, __m128 vy, __m128 vc, float* rb3, double* tx, double* ty, int* tc) {
  const float bx = HSum(vx), by = HSum(vy), bc = HSum(vc);
  rb3[0] = bx;
  rb3[1] = by;
  rb3[2] = bc;
  *tx += bx;
  *ty += by;
  *tc += static_cast<int>(bc);
}

// Pass 1's gather for the reference-gradient mode, one row, four pixels at
// a time (SSE2): bilinear samples of the frame at the warped positions into
// wys (iw), J from the reference gradient into wxs (jraw), validity bytes,
// and the per-16-pixel-block sums (sample, reference, count) of the valid
// pixels. Invalid pixels carry w = (0, 0) from WarpRow, so their lookups stay
// inside the image and their contributions are multiplied by 0.
void GatherRowReference(int w, int nbx, const float* __restrict base, int stride, const float* __restrict okr,
                        const float* __restrict jr, const float* __restrict ref, float* __restrict wxs,
                        float* __restrict wys, uint8_t* __restrict val, float* __restrict rb, double* sum_x, double* sum_y,
                        int* count) {
  const __m128 fstride = _mm_set1_ps(static_cast<float>(stride)), zero = _mm_setzero_ps();
  double tx = 0, ty = 0;
  int tc = 0;
  int u = 0;
  alignas(16) int id[4];
  for (int b = 0; b < nbx; ++b) {
    __m128 vx = zero, vy = zero, vc = zero;
    for (int k = 0; k < kGainBlock; k += 4, u += 4) {
      const __m128 ok = _mm_loadu_ps(okr + u);
      const __m128 wx = _mm_loadu_ps(wxs + u), wy = _mm_loadu_ps(wys + u);
      const __m128i xi = _mm_cvttps_epi32(wx), yi = _mm_cvttps_epi32(wy);
      const __m128 xf = _mm_cvtepi32_ps(xi), yf = _mm_cvtepi32_ps(yi);
      const __m128 a = _mm_sub_ps(wx, xf), bb = _mm_sub_ps(wy, yf);
      _mm_store_si128(reinterpret_cast<__m128i*>(id), _mm_cvtps_epi32(_mm_add_ps(_mm_mul_ps(yf, fstride), xf)));  // exact below 2^24
      const float *p0 = base + id[0], *p1 = base + id[1], *p2 = base + id[2], *p3 = base + id[3];
      const __m128 i00 = _mm_setr_ps(p0[0], p1[0], p2[0], p3[0]);
      const __m128 i01 = _mm_setr_ps(p0[1], p1[1], p2[1], p3[1]);
      const __m128 i10 = _mm_setr_ps(p0[stride], p1[stride], p2[stride], p3[stride]);
      const __m128 i11 = _mm_setr_ps(p0[stride + 1], p1[stride + 1], p2[stride + 1], p3[stride + 1]);
      const __m128 top = _mm_add_ps(i00, _mm_mul_ps(a, _mm_sub_ps(i01, i00)));
      const __m128 bot = _mm_add_ps(i10, _mm_mul_ps(a, _mm_sub_ps(i11, i10)));
      const __m128 smp = _mm_mul_ps(_mm_add_ps(top, _mm_mul_ps(bb, _mm_sub_ps(bot, top))), ok);
      _mm_storeu_ps(wys + u, smp);
      _mm_storeu_ps(wxs + u, _mm_loadu_ps(jr + u));  // already 0 where invalid
      vx = _mm_add_ps(vx, smp);
      vy = _mm_add_ps(vy, _mm_mul_ps(_mm_loadu_ps(ref + u), ok));
      vc = _mm_add_ps(vc, ok);
      const int m = _mm_movemask_ps(_mm_cmpneq_ps(ok, zero));
      val[u] = m & 1;
      val[u + 1] = (m >> 1) & 1;
      val[u + 2] = (m >> 2) & 1;
      val[u + 3] = (m >> 3) & 1;
    }
    EndBlock(vx, vy, vc, rb + 3 * b, &tx, &ty, &tc);
  }
  for (; u < w; ++u) {  // past the last whole block
    val[u] = okr[u] != 0.0f;
    if (!val[u]) continue;
    const float wx = wxs[u], wy = wys[u];
    const int x0 = static_cast<int>(wx), y0 = static_cast<int>(wy);
    const float a = wx - x0, b = wy - y0;
    const float* r0 = base + static_cast<size_t>(y0) * stride + x0;
    const float* r1 = r0 + stride;
    const float top = r0[0] + a * (r0[1] - r0[0]), bot = r1[0] + a * (r1[1] - r1[0]);
    wys[u] = top + b * (bot - top);
    wxs[u] = jr[u];
    tx += wys[u];
    ty += ref[u];
    ++tc;
  }
  *sum_x = tx;
  *sum_y = ty;
  *count = tc;
}

// The frame interleaved with its 3x3 Sobel gradient (scaled 1/8, replicated
// border, as cv::Sobel): quad[v w + u] = (I, dI/dx, dI/dy, 0), one pass,
// four pixels at a time (SSE2).
void InterleaveWithSobel(const cv::Mat& img, std::array<float, 4>* __restrict quad) {
  const int w = img.cols, h = img.rows;
  const __m128 two = _mm_set1_ps(2.0f), eighth = _mm_set1_ps(0.125f), zero = _mm_setzero_ps();
  auto scalar = [&](const float* rm, const float* r0, const float* rp, int u, std::array<float, 4>* q) {
    const int um = std::max(u - 1, 0), up = std::min(u + 1, w - 1);
    const float gx = ((rm[up] - rm[um]) + 2 * (r0[up] - r0[um]) + (rp[up] - rp[um])) * 0.125f;
    const float gy = ((rp[um] + 2 * rp[u] + rp[up]) - (rm[um] + 2 * rm[u] + rm[up])) * 0.125f;
    *q = {r0[u], gx, gy, 0.0f};
  };
  for (int v = 0; v < h; ++v) {
    const float* rm = img.ptr<float>(std::max(v - 1, 0));
    const float* r0 = img.ptr<float>(v);
    const float* rp = img.ptr<float>(std::min(v + 1, h - 1));
    std::array<float, 4>* out = quad + static_cast<size_t>(v) * w;
    scalar(rm, r0, rp, 0, &out[0]);
    int u = 1;
    for (; u + 4 < w; u += 4) {  // pixels u .. u + 3, neighbours u - 1 .. u + 4 inside the row
      const __m128 m_l = _mm_loadu_ps(rm + u - 1), m_c = _mm_loadu_ps(rm + u), m_r = _mm_loadu_ps(rm + u + 1);
      const __m128 c_l = _mm_loadu_ps(r0 + u - 1), c_c = _mm_loadu_ps(r0 + u), c_r = _mm_loadu_ps(r0 + u + 1);
      const __m128 p_l = _mm_loadu_ps(rp + u - 1), p_c = _mm_loadu_ps(rp + u), p_r = _mm_loadu_ps(rp + u + 1);
      __m128 gx = _mm_add_ps(_mm_add_ps(_mm_sub_ps(m_r, m_l), _mm_sub_ps(p_r, p_l)), _mm_mul_ps(two, _mm_sub_ps(c_r, c_l)));
      __m128 gy = _mm_sub_ps(_mm_add_ps(_mm_add_ps(p_l, p_r), _mm_mul_ps(two, p_c)),
                             _mm_add_ps(_mm_add_ps(m_l, m_r), _mm_mul_ps(two, m_c)));
      gx = _mm_mul_ps(gx, eighth);
      gy = _mm_mul_ps(gy, eighth);
      __m128 i = c_c, z = zero;
      _MM_TRANSPOSE4_PS(i, gx, gy, z);  // now one pixel per register
      _mm_storeu_ps(out[u].data(), i);
      _mm_storeu_ps(out[u + 1].data(), gx);
      _mm_storeu_ps(out[u + 2].data(), gy);
      _mm_storeu_ps(out[u + 3].data(), z);
    }
    for (; u < w; ++u) scalar(rm, r0, rp, u, &out[u]);
  }
}

// Pass 1's gather for the frame-gradient modes, one row, four pixels at a
// time (SSE2): one bilinear lookup of the interleaved (I, dI/dx, dI/dy, 0)
// frame per pixel, transposed to four pixels per channel; J = cf grad I(w) .
// dw/dgamma + cr J_ref (kFrame: 1, 0; kEsm: 1/2, 1/2). Outputs as
// GatherRowReference.
void GatherRowFrame(int w, int nbx, const std::array<float, 4>* __restrict quad, int stride, float cf, float cr,
                    const float* __restrict okr, const float* __restrict jr, const float* __restrict dwxr,
                    const float* __restrict dwyr, const float* __restrict ref, float* __restrict wxs,
                    float* __restrict wys, uint8_t* __restrict val, float* __restrict rb, double* sum_x, double* sum_y,
                    int* count) {
  const __m128 zero = _mm_setzero_ps(), vcf = _mm_set1_ps(cf), vcr = _mm_set1_ps(cr);
  const __m128 fstride = _mm_set1_ps(static_cast<float>(stride)), four_f = _mm_set1_ps(4.0f);
  const float* base = quad[0].data();
  const size_t row = 4 * static_cast<size_t>(stride);
  double tx = 0, ty = 0;
  int tc = 0;
  int u = 0;
  auto four = [&](int u0, __m128* smp_out) {
    const __m128 ok = _mm_loadu_ps(okr + u0);
    const __m128 wx = _mm_loadu_ps(wxs + u0), wy = _mm_loadu_ps(wys + u0);
    const __m128 xf = _mm_cvtepi32_ps(_mm_cvttps_epi32(wx)), yf = _mm_cvtepi32_ps(_mm_cvttps_epi32(wy));
    const __m128 a = _mm_sub_ps(wx, xf), b = _mm_sub_ps(wy, yf);
    alignas(16) int id[4];  // float offsets of the top-left samples, exact below 2^24
    _mm_store_si128(reinterpret_cast<__m128i*>(id), _mm_cvtps_epi32(_mm_mul_ps(_mm_add_ps(_mm_mul_ps(yf, fstride), xf), four_f)));
    __m128 c[4];
    auto lerp4 = [&](int k, __m128 ak, __m128 bk) {
      const float* q0 = base + id[k];
      const float* q1 = q0 + row;
      const __m128 p00 = _mm_loadu_ps(q0), p01 = _mm_loadu_ps(q0 + 4), p10 = _mm_loadu_ps(q1), p11 = _mm_loadu_ps(q1 + 4);
      const __m128 top = _mm_add_ps(p00, _mm_mul_ps(ak, _mm_sub_ps(p01, p00)));
      const __m128 bot = _mm_add_ps(p10, _mm_mul_ps(ak, _mm_sub_ps(p11, p10)));
      c[k] = _mm_add_ps(top, _mm_mul_ps(bk, _mm_sub_ps(bot, top)));
    };
    lerp4(0, _mm_shuffle_ps(a, a, 0x00), _mm_shuffle_ps(b, b, 0x00));
    lerp4(1, _mm_shuffle_ps(a, a, 0x55), _mm_shuffle_ps(b, b, 0x55));
    lerp4(2, _mm_shuffle_ps(a, a, 0xAA), _mm_shuffle_ps(b, b, 0xAA));
    lerp4(3, _mm_shuffle_ps(a, a, 0xFF), _mm_shuffle_ps(b, b, 0xFF));
    _MM_TRANSPOSE4_PS(c[0], c[1], c[2], c[3]);  // c[0] = I, c[1] = dI/dx, c[2] = dI/dy of the four pixels
    const __m128 smp = _mm_mul_ps(c[0], ok);
    const __m128 jf = _mm_add_ps(_mm_mul_ps(c[1], _mm_loadu_ps(dwxr + u0)), _mm_mul_ps(c[2], _mm_loadu_ps(dwyr + u0)));
    const __m128 J = _mm_mul_ps(_mm_add_ps(_mm_mul_ps(vcf, jf), _mm_mul_ps(vcr, _mm_loadu_ps(jr + u0))), ok);
    _mm_storeu_ps(wys + u0, smp);
    _mm_storeu_ps(wxs + u0, J);
    const int m = _mm_movemask_ps(_mm_cmpneq_ps(ok, zero));
    val[u0] = m & 1;
    val[u0 + 1] = (m >> 1) & 1;
    val[u0 + 2] = (m >> 2) & 1;
    val[u0 + 3] = (m >> 3) & 1;
    *smp_out = smp;
    return ok;
  };
  for (int bk = 0; bk < nbx; ++bk) {
    __m128 vx = zero, vy = zero, vc = zero;
    for (int k = 0; k < kGainBlock; k += 4, u += 4) {
      __m128 smp;
      const __m128 ok = four(u, &smp);
      vx = _mm_add_ps(vx, smp);
      vy = _mm_add_ps(vy, _mm_mul_ps(_mm_loadu_ps(ref + u), ok));
      vc = _mm_add_ps(vc, ok);
    }
    EndBlock(vx, vy, vc, rb + 3 * bk, &tx, &ty, &tc);
  }
  for (; u < w; ++u) {  // past the last whole block
    val[u] = okr[u] != 0.0f;
    if (!val[u]) continue;
    const float wx = wxs[u], wy = wys[u];
    const int x0 = static_cast<int>(wx), y0 = static_cast<int>(wy);
    const float a = wx - x0, b = wy - y0;
    const float* q0 = base + 4 * (static_cast<size_t>(y0) * stride + x0);
    const float* q1 = q0 + 4 * static_cast<size_t>(stride);
    float ch[3];
    for (int c = 0; c < 3; ++c) {
      const float top = q0[c] + a * (q0[4 + c] - q0[c]), bot = q1[c] + a * (q1[4 + c] - q1[c]);
      ch[c] = top + b * (bot - top);
    }
    wys[u] = ch[0];
    wxs[u] = cf * (ch[1] * dwxr[u] + ch[2] * dwyr[u]) + cr * jr[u];
    tx += ch[0];
    ty += ref[u];
    ++tc;
  }
  *sum_x = tx;
  *sum_y = ty;
  *count = tc;
}

}  // namespace

Status PlanarParallax::Options::Validate() const {
  std::ostringstream e;
  if (window_radius < 0 || window_radius > 7) e << "depth.window_radius must be in [0, 7], got " << window_radius;
  else if (!(huber_k > 0)) e << "depth.huber_k must be > 0, got " << huber_k;
  else if (!(gross_outlier_k > huber_k)) e << "depth.gross_outlier_k must be > huber_k, got " << gross_outlier_k;
  else if (!(psf_sigma_px >= 0 && psf_sigma_px <= 20)) e << "depth.psf_sigma_px must be in [0, 20], got " << psf_sigma_px;
  else if (!(noise_sigma >= 0 && noise_sigma < 100)) e << "depth.noise_sigma must be in [0, 100), got " << noise_sigma;
  else if (!(prior_information >= 0)) e << "depth.prior_information must be >= 0, got " << prior_information;
  else if (!(min_valid_fraction >= 0 && min_valid_fraction <= 1)) e << "depth.min_valid_fraction must be in [0, 1], got " << min_valid_fraction;
  else if (fine_window_radius < -1 || fine_window_radius >= window_radius) {
    e << "depth.fine_window_radius must be -1 (off) or in [0, window_radius), got " << fine_window_radius;
  }
  else if (threads < 0 || threads > 256) e << "depth.threads must be in [0, 256], got " << threads;
  else if (!(initial_search_px >= 0 && initial_search_px <= 64)) e << "depth.initial_search_px must be in [0, 64], got " << initial_search_px;
  else if (!(max_gain_ratio == 0 || (max_gain_ratio > 1 && max_gain_ratio <= 1000))) e << "depth.max_gain_ratio must be 0 (off) or in (1, 1000], got " << max_gain_ratio;
  else if (!(max_sigma_ratio == 0 || (max_sigma_ratio > 1 && max_sigma_ratio <= 1000))) e << "depth.max_sigma_ratio must be 0 (off) or in (1, 1000], got " << max_sigma_ratio;
  if (!e.str().empty()) return Status::Error(e.str());
  return refine.Validate();  // off too: a bad value is named before someone turns it on
}

Status PlanarParallax::FilterOptions::Validate() const {
  std::ostringstream e;
  if (!(max_rel_sigma > 0 && max_rel_sigma <= 1)) e << "depth.max_rel_sigma must be in (0, 1], got " << max_rel_sigma;
  else if (!(max_residual_sigmas > 0)) e << "depth.max_residual_sigmas must be > 0, got " << max_residual_sigmas;
  else if (!(max_median_sigmas > 0)) e << "depth.max_median_sigmas must be > 0, got " << max_median_sigmas;
  else if (!(min_parallax_deg >= 0 && min_parallax_deg < 90)) e << "depth.min_parallax_deg must be in [0, 90), got " << min_parallax_deg;
  else if (!(min_texture_snr >= 0)) e << "depth.min_texture_snr must be >= 0, got " << min_texture_snr;
  else if (!(max_window_relief_m >= 0)) e << "depth.max_window_relief_m must be >= 0, got " << max_window_relief_m;
  return e.str().empty() ? Status::Ok() : Status::Error(e.str());
}

PlanarParallax::PlanarParallax(const Eigen::Matrix3d& K, int width, int height, const Options& options)
    : K_(K), K_inv_(K.inverse()), width_(width), height_(height), options_(options),
      refiner_(K, width, height, options.refine) {
  const double cx = K(0, 2), cy = K(1, 2), fx = width - 1 - cx, fy = height - 1 - cy;
  const double corner2 = std::max({cx * cx + cy * cy, fx * fx + cy * cy, cx * cx + fy * fy, fx * fx + fy * fy});
  inv_corner2_ = corner2 > 0 ? 1 / corner2 : 1;
}

double PlanarParallax::noise_sigma() const {
  if (options_.noise_sigma > 0) return options_.noise_sigma;
  return frames_ > 0 ? std::sqrt(sigma2_sum_ / frames_) : 1.0;
}

Status PlanarParallax::Reset(const cv::Mat& image, const Rigid3d& world_from_ref, const ReferencePlane& plane,
                             Timestamp timestamp, uint64_t sequence) {
  have_reference_ = false;
  TD_RETURN_IF_ERROR(options_.Validate());
  TD_RETURN_IF_ERROR(ValidateMonoImage(image, width_, height_).WithContext("reference image"));
  if (!world_from_ref.IsFinite()) return Status::Error("reference pose is not finite");
  TD_RETURN_IF_ERROR(plane.Validate());
  ref_ = ToFloatGrey(image);
  cv::Sobel(ref_, ref_gx_, CV_32F, 1, 0, 3, 1.0 / 8, 0, cv::BORDER_REPLICATE);
  cv::Sobel(ref_, ref_gy_, CV_32F, 0, 1, 3, 1.0 / 8, 0, cv::BORDER_REPLICATE);
  full_scale_ = 255.0;
  // The reference is the first sample of every pixel's intensity. Its noise
  // is raw, the frames' is interpolated (variance kInterpolatedNoise times
  // smaller), so it weighs kInterpolatedNoise.
  sw_ = cv::Mat(height_, width_, CV_32F, cv::Scalar(kInterpolatedNoise));
  sj_ = cv::Mat::zeros(height_, width_, CV_32F);
  sjj_ = cv::Mat::zeros(height_, width_, CV_32F);
  sy_ = cv::Mat::zeros(height_, width_, CV_32F);
  sjy_ = cv::Mat::zeros(height_, width_, CV_32F);
  A_ = cv::Mat::zeros(height_, width_, CV_32F);
  gamma_ = cv::Mat::zeros(height_, width_, CV_32F);
  sr2_ = cv::Mat::zeros(height_, width_, CV_32F);
  if (options_.refine.enabled) refiner_.SetReference(ref_);
  world_from_ref_ = world_from_ref;
  world_from_last_ = world_from_ref;
  plane_ = plane;
  timestamp_ = timestamp;
  sequence_ = sequence;
  frames_ = 0;
  sigma2_sum_ = 0;
  frame_sigmas_.clear();
  last_valid_fraction_ = 1;
  max_baseline_m_ = 0;
  have_reference_ = true;
  return Status::Ok();
}

void PlanarParallax::InitialSearch(const Eigen::Matrix3d& G_full, const Eigen::Vector3d& e_full, int threads) {
  // At half resolution (a quarter of the pixels; pyrDown's blur widens the
  // basin too): full-resolution p = 2 p' + 0.5, so G' = A^-1 G A, e' = A^-1 e.
  cv::Mat ref, img;
  cv::pyrDown(ref_, ref);
  cv::pyrDown(scratch_.img, img);
  const int w = ref.cols, h = ref.rows;
  Eigen::Matrix3d A;
  A << 2, 0, 0.5, 0, 2, 0.5, 0, 0, 1;
  const Eigen::Matrix3d A_inv = A.inverse();
  const Eigen::Matrix3d G = A_inv * G_full * A;
  const Eigen::Vector3d e = A_inv * e_full;
  // The parallax per unit gamma at the image centre sets the step (0.5 px here, 1 px at full resolution).
  const Eigen::Vector3d c = G * Eigen::Vector3d((w - 1) / 2.0, (h - 1) / 2.0, 1);
  if (!(c.z() > 1e-9)) return;
  const Eigen::Vector2d wc = c.head<2>() / c.z();
  const double px_per_gamma = (e.head<2>() - wc * e.z()).norm() / c.z();
  if (!(px_per_gamma > 1e-9)) return;  // no baseline
  const double step = 0.5 / px_per_gamma;
  const int K = static_cast<int>(std::floor(options_.initial_search_px));  // full-resolution pixels = half-resolution half-pixels
  const int ksize = 2 * options_.window_radius + 1;
  // Global photometric offset (the gain/bias fit comes later, per frame).
  const float offset = static_cast<float>(cv::mean(ref)[0] - cv::mean(img)[0]);
  const float wmax = static_cast<float>(w - 1), hmax = static_cast<float>(h - 1);
  const float big = 1e6f;  // squared difference charged where the warp leaves the frame
  const float g00 = G(0, 0), g01 = G(0, 1), g02 = G(0, 2), g10 = G(1, 0), g11 = G(1, 1), g12 = G(1, 2), g20 = G(2, 0),
              g21 = G(2, 1), g22 = G(2, 2), ex = e.x(), ey = e.y(), ez = e.z();
  cv::Mat diff(h, w, CV_32F), cost, best(h, w, CV_32F, cv::Scalar(std::numeric_limits<float>::max())), cost0;
  cv::Mat best_k(h, w, CV_32S, cv::Scalar(0));
  for (int k = -K; k <= K; ++k) {
    const float g = static_cast<float>(k * step);
    ParallelFor(0, h, threads, [&](int v) {
      float* __restrict pd = diff.ptr<float>(v);
      const float* __restrict pr = ref.ptr<float>(v);
      const float fv = static_cast<float>(v);
      const float bx = g01 * fv + g02 + g * ex, by = g11 * fv + g12 + g * ey, bz = g21 * fv + g22 + g * ez;
      for (int u = 0; u < w; ++u) {
        const float fu = static_cast<float>(u);
        const float qx = g00 * fu + bx, qy = g10 * fu + by, qz = g20 * fu + bz;
        if (!(qz > 1e-6f)) { pd[u] = big; continue; }
        const float wx = qx / qz, wy = qy / qz;
        if (!(wx >= 0 && wy >= 0 && wx < wmax && wy < hmax)) { pd[u] = big; continue; }
        const int x0 = static_cast<int>(wx), y0 = static_cast<int>(wy);
        const float a = wx - x0, b = wy - y0;
        const float* r0 = img.ptr<float>(y0) + x0;
        const float* r1 = img.ptr<float>(y0 + 1) + x0;
        const float top = r0[0] + a * (r0[1] - r0[0]), bot = r1[0] + a * (r1[1] - r1[0]);
        const float dd = top + b * (bot - top) + offset - pr[u];
        pd[u] = dd * dd;
      }
    });
    cv::boxFilter(diff, cost, CV_32F, {ksize, ksize}, {-1, -1}, false, cv::BORDER_REPLICATE);
    if (k == 0) cost0 = cost.clone();
    for (int v = 0; v < h; ++v) {
      const float* pc = cost.ptr<float>(v);
      float* pb = best.ptr<float>(v);
      int* pk = best_k.ptr<int>(v);
      for (int u = 0; u < w; ++u)
        if (pc[u] < pb[u]) {
          pb[u] = pc[u];
          pk[u] = k;
        }
    }
  }
  // The noise level from the data: most windows' best hypothesis leaves noise alone.
  std::vector<float> sample;
  for (int v = 0; v < h; v += 2)
    for (int u = 0; u < w; u += 2)
      if (best.at<float>(v, u) < big) sample.push_back(best.at<float>(v, u));
  if (sample.size() < 100) return;
  const float noise_window = std::max(Median(std::move(sample)), 1e-3f);  // about (2r+1)^2 sigma_d^2
  // Keep a hypothesis only where the plane is plainly inconsistent with the
  // frame (its window SSD over 10 times the typical best), the hypothesis
  // explains the window (under a quarter of the plane's SSD), and it is not
  // at the search's end. (Looser rules start textured ground off its plane:
  // 3 and a half took seq60's median depth error from 0.049 to 0.053 %.)
  constexpr float kp = 10.0f, kb = 0.25f;
  for (int v = 0; v < height_; ++v) {
    const int vh = std::min(v / 2, h - 1);
    const float *pb = best.ptr<float>(vh), *p0 = cost0.ptr<float>(vh);
    const int* pk = best_k.ptr<int>(vh);
    float* gam = gamma_.ptr<float>(v);
    for (int u = 0; u < width_; ++u) {
      const int uh = std::min(u / 2, w - 1);
      const bool take = pk[uh] != 0 && std::abs(pk[uh]) < K && p0[uh] < big && p0[uh] > kp * noise_window &&
                        pb[uh] < kb * p0[uh];
      gam[u] = take ? static_cast<float>(pk[uh] * step) : 0.0f;
    }
  }
}

double PlanarParallax::typical_frame_sigma() const { return frame_sigmas_.empty() ? 0.0 : Median(frame_sigmas_); }

bool PlanarParallax::CanRefine() const {
  return have_reference_ && options_.refine.enabled && frames_ >= options_.refine.min_frames;
}

StatusOr<PlanarParallax::Refined> PlanarParallax::RefinePose(const cv::Mat& image, const Rigid3d& world_from_cam) {
  if (!have_reference_) return Status::Error("no reference image (call Reset first)");
  TD_RETURN_IF_ERROR(ValidateMonoImage(image, width_, height_).WithContext("frame"));
  if (!world_from_cam.IsFinite()) return Status::Error("frame pose is not finite");
  Refined out;
  out.world_from_cam = world_from_cam;
  if (!CanRefine()) {
    out.result.fallback = "reference too young";
    return out;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const Falloff falloff{vignetting_.x(), vignetting_.y(), K_(0, 2), K_(1, 2), inv_corner2_};
  out.result = refiner_.Refine(ToFloatGrey(image), RelativeMotionBetween(world_from_ref_, world_from_cam), gamma_,
                               plane_, falloff);
  if (out.result.refined) {  // (R, T) is cam_from_ref
    out.world_from_cam = world_from_ref_ * Rigid3d(out.result.motion.R, out.result.motion.T).Inverse();
  }
  out.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

StatusOr<PlanarParallax::FrameStats> PlanarParallax::AddFrame(const cv::Mat& image, const Rigid3d& world_from_cam) {
  if (!have_reference_) return Status::Error("no reference image (call Reset first)");
  TD_RETURN_IF_ERROR(ValidateMonoImage(image, width_, height_).WithContext("frame"));
  if (!world_from_cam.IsFinite()) return Status::Error("frame pose is not finite");
  const size_t n = static_cast<size_t>(width_) * height_;
  FrameStats stats;
  const RelativeMotion m = RelativeMotionBetween(world_from_ref_, world_from_cam);
  stats.baseline_m = (world_from_cam.t - world_from_ref_.t).norm();
  // The plane-induced homography and the epipole (DESIGN "RMFPP").
  const Eigen::Matrix3d G = K_ * (m.R - m.T * plane_.N.transpose() / plane_.d) * K_inv_;
  const Eigen::Vector3d e = K_ * m.T / plane_.d;

  Scratch& sc = scratch_;
  image.convertTo(sc.img, CV_32F, image.depth() == CV_16U ? 1.0 / 257.0 : 1.0);
  if (options_.gradient != Options::Gradient::kReference) {
    // Interleaved (I, dI/dx, dI/dy, 0) so one bilinear lookup fetches all three.
    sc.quad.resize(n);
    InterleaveWithSobel(sc.img, sc.quad.data());
  }
  const int threads = ResolveThreads(options_.threads);
  if (frames_ == 0 && options_.initial_search_px > 0) InitialSearch(G, e, threads);

  const SampleSums tot = WarpAndSample(G, e, threads);
  stats.valid_fraction = tot.n / static_cast<double>(n);
  last_valid_fraction_ = stats.valid_fraction;
  if (stats.valid_fraction < options_.min_valid_fraction || tot.n < 100) return stats;  // skipped

  const Eigen::Vector2d vignetting_before = vignetting_;
  bool fitted = options_.fit_vignetting && FitPhotometric(G, &stats.gain, &stats.bias);
  if (!fitted) FitGainBias(tot, &stats.gain, &stats.bias);
  if (options_.max_gain_ratio > 0 &&
      !(stats.gain >= 1 / options_.max_gain_ratio && stats.gain <= options_.max_gain_ratio)) {
    vignetting_ = vignetting_before;
    stats.refused = "photometric gain " + std::to_string(stats.gain) + " against the reference";
    return stats;
  }
  if (fitted && vignetting_.squaredNorm() > 0) ApplyVignetting(G, threads);
  stats.vignetting_a1 = options_.fit_vignetting ? vignetting_.x() : 0;
  stats.vignetting_a2 = options_.fit_vignetting ? vignetting_.y() : 0;
  const float gain = static_cast<float>(stats.gain), bias = static_cast<float>(stats.bias);
  const double sigma_r = std::max(ResidualSigma(gain, bias, threads), 0.05);
  stats.residual_sigma = sigma_r;
  // The gate's yardstick has a floor: a frame that repeats the reference's
  // own image (a camera that re-sends a buffer, a test source that cycles
  // images) warps with residual ~0, and a median of those would refuse
  // every real frame after it. A real 8-bit camera's interpolated residual
  // is never under about 1 grey (quantisation plus read noise).
  constexpr double kMinTypicalSigma = 1.0;
  double typical = frame_sigmas_.size() >= 2 ? Median(frame_sigmas_) : prior_frame_sigma_;
  if (options_.max_sigma_ratio > 0 && typical > 0) {
    typical = std::max(typical, kMinTypicalSigma);
    if (!(sigma_r <= options_.max_sigma_ratio * typical)) {
      vignetting_ = vignetting_before;
      stats.refused = "residual sigma " + std::to_string(sigma_r) + " grey, " + std::to_string(sigma_r / typical) +
                      " times the reference's median";
      return stats;
    }
  }
  frame_sigmas_.push_back(sigma_r);
  // Residual = interpolated frame noise (kInterpolatedNoise sigma^2) plus
  // the intensity estimate's (about that over the samples so far).
  const double samples = frames_ + 1.0;
  sigma2_sum_ += sigma_r * sigma_r / (kInterpolatedNoise * (1 + 1 / samples));
  const double sigma_use = options_.noise_sigma > 0
                               ? options_.noise_sigma * std::sqrt(kInterpolatedNoise * (1 + 1 / samples))
                               : sigma_r;
  FoldAndUpdate(gain, bias, static_cast<float>(options_.huber_k * sigma_use),
                static_cast<float>(options_.gross_outlier_k * sigma_use), threads);
  ++frames_;
  world_from_last_ = world_from_cam;
  max_baseline_m_ = std::max(max_baseline_m_, stats.baseline_m);
  stats.used = true;
  return stats;
}

// Pass 1: warp every reference pixel with the current gamma; sample the
// frame (and, for kFrame/kEsm, its gradient) there; J_raw = grad I(w) . dw/dgamma.
// Fills scratch_.iw, jraw, valid and the per-row block sums of the gain fit.
PlanarParallax::SampleSums PlanarParallax::WarpAndSample(const Eigen::Matrix3d& G, const Eigen::Vector3d& e, int threads) {
  const int w = width_, h = height_;
  const size_t n = static_cast<size_t>(w) * h;
  Scratch& sc = scratch_;
  sc.iw.resize(n);
  sc.jraw.resize(n);
  sc.valid.resize(n);
  std::vector<SampleSums> sums(h);
  const Options::Gradient mode = options_.gradient;
  const float wmax = static_cast<float>(w - 1), hmax = static_cast<float>(h - 1);
  const float Gf[9] = {static_cast<float>(G(0, 0)), static_cast<float>(G(0, 1)), static_cast<float>(G(0, 2)),
                       static_cast<float>(G(1, 0)), static_cast<float>(G(1, 1)), static_cast<float>(G(1, 2)),
                       static_cast<float>(G(2, 0)), static_cast<float>(G(2, 1)), static_cast<float>(G(2, 2))};
  const float ef[3] = {static_cast<float>(e.x()), static_cast<float>(e.y()), static_cast<float>(e.z())};
  const int nbx = w / kGainBlock;
  sc.row_blocks.assign(static_cast<size_t>(h) * nbx * 3, 0.0f);
  float* row_blocks = sc.row_blocks.data();
  const cv::Mat& img = sc.img;
  ParallelFor(0, h, threads, [&](int v) {
    // Row-local warp validity, dw/dgamma and reference-gradient J (stay in L1).
    thread_local std::vector<float> okrow, jrowbuf, dwxbuf, dwybuf;
    okrow.resize(static_cast<size_t>(w));
    jrowbuf.resize(static_cast<size_t>(w));
    dwxbuf.resize(static_cast<size_t>(w));
    dwybuf.resize(static_cast<size_t>(w));
    const float* gam = gamma_.ptr<float>(v);
    const float* ref = ref_.ptr<float>(v);
    const float *rgx = ref_gx_.ptr<float>(v), *rgy = ref_gy_.ptr<float>(v);
    float* wxs = &sc.jraw[static_cast<size_t>(v) * w];  // reuse jraw/iw rows as scratch for w
    float* wys = &sc.iw[static_cast<size_t>(v) * w];
    uint8_t* val = &sc.valid[static_cast<size_t>(v) * w];
    // (a) Branch-free arithmetic (vectorises): warp, validity, dw/dgamma, J
    // from the reference gradient mapped through dw/dp = (G_xy - w G_z) / q_z.
    if (mode == Options::Gradient::kReference) {
      WarpRow<false>(gam, rgx, rgy, w, static_cast<float>(v), Gf, ef, wmax, hmax, wxs, wys, okrow.data(), jrowbuf.data(),
                     nullptr, nullptr);
    } else {
      WarpRow<true>(gam, rgx, rgy, w, static_cast<float>(v), Gf, ef, wmax, hmax, wxs, wys, okrow.data(), jrowbuf.data(),
                    dwxbuf.data(), dwybuf.data());
    }
    // (b) Gather: bilinear samples of the frame (and its gradient) and J, with
    // the row's share of the block means (sample, reference, count) for the
    // gain/bias fit.
    double sum_x = 0, sum_y = 0;
    int count = 0;
    float* rb = row_blocks + static_cast<size_t>(v) * nbx * 3;
    if (mode == Options::Gradient::kReference) {
      GatherRowReference(w, nbx, img.ptr<float>(0), static_cast<int>(img.step1()), okrow.data(), jrowbuf.data(), ref, wxs,
                         wys, val, rb, &sum_x, &sum_y, &count);
    } else {
      const float cf = mode == Options::Gradient::kFrame ? 1.0f : 0.5f;
      GatherRowFrame(w, nbx, sc.quad.data(), w, cf, 1.0f - cf, okrow.data(), jrowbuf.data(), dwxbuf.data(), dwybuf.data(),
                     ref, wxs, wys, val, rb, &sum_x, &sum_y, &count);
    }
    sums[v] = {static_cast<double>(count), sum_x, sum_y};
  });
  SampleSums tot;
  for (const SampleSums& s : sums) {
    tot.n += s.n;
    tot.x += s.x;
    tot.y += s.y;
  }
  return tot;
}

// Per-frame gain/bias compensation: I_r ~ gain * I_i(w) + bias, fitted by
// least squares on kGainBlock-square block means. Fitting raw pixels would
// bias the gain low (noise in the regressor: regression dilution); block
// means average the noise away and keep the field-scale contrast.
std::vector<PlanarParallax::BlockMean> PlanarParallax::BlockMeans() const {
  const int h = height_, nbx = width_ / kGainBlock;
  const float* row_blocks = scratch_.row_blocks.data();
  std::vector<BlockMean> blocks;
  for (int by = 0; by + kGainBlock <= h; by += kGainBlock)
    for (int bx = 0; bx < nbx; ++bx) {
      double mx = 0, my = 0, cnt = 0;
      for (int v = by; v < by + kGainBlock; ++v) {
        const float* rb = row_blocks + (static_cast<size_t>(v) * nbx + bx) * 3;
        mx += rb[0];
        my += rb[1];
        cnt += rb[2];
      }
      if (cnt < kGainBlock * kGainBlock * 9 / 10) continue;
      blocks.push_back({mx / cnt, my / cnt, bx * kGainBlock + 0.5 * (kGainBlock - 1), by + 0.5 * (kGainBlock - 1)});
    }
  return blocks;
}

void PlanarParallax::FitGainBias(const SampleSums& tot, double* gain, double* bias) const {
  const std::vector<BlockMean> blocks = BlockMeans();
  // Robust fit: start from gain 1 and the median offset (occluded blocks are
  // high-leverage, so a plain first least-squares pass is already ruined),
  // drop blocks off by more than 3 robust sigmas, refit on the rest.
  *gain = 1;
  *bias = 0;
  if (blocks.size() >= 8) {
    std::vector<double> off;
    for (const auto& b : blocks) off.push_back(b.y - b.x);
    double g = 1, c = Median(std::move(off));
    bool fitted = false;
    for (int pass = 0; pass < 2; ++pass) {
      std::vector<double> res;
      for (const auto& b : blocks) res.push_back(std::abs(g * b.x + c - b.y));
      const double cut = 3 * 1.4826 * std::max(Median(res), 0.1);
      double sn = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
      for (size_t k = 0; k < blocks.size(); ++k) {
        if (res[k] > cut) continue;
        sn += 1;
        sx += blocks[k].x;
        sy += blocks[k].y;
        sxx += blocks[k].x * blocks[k].x;
        sxy += blocks[k].x * blocks[k].y;
      }
      const double var_x = sn > 0 ? sxx / sn - (sx / sn) * (sx / sn) : 0;
      if (sn < 8 || var_x < 1e-3) break;
      const double gn = (sxy / sn - (sx / sn) * (sy / sn)) / var_x;
      if (!(gn > 0.2 && gn < 5)) break;  // implausible: keep the previous fit
      g = gn;
      c = sy / sn - gn * sx / sn;
      fitted = true;
    }
    if (fitted) {
      *gain = g;
      *bias = c;
      return;
    }
  }
  if (tot.n > 0 && tot.x > 0) {
    *gain = tot.y / tot.x;  // too little block contrast: match the means
    if (!(*gain > 0.2 && *gain < 5)) *gain = 1;
  }
}

double PlanarParallax::Rho2(double u, double v) const {
  const double du = u - K_(0, 2), dv = v - K_(1, 2);
  return (du * du + dv * dv) * inv_corner2_;
}

bool PlanarParallax::FitPhotometric(const Eigen::Matrix3d& G, double* gain, double* bias) {
  // Block means: y (reference) at the block's centre c_r, x (frame sample)
  // seen at c_i = G c_r (the plane's homography; parallax moves it by
  // pixels, the falloff changes over hundreds). Model:
  //   y = g x V(c_r) / V(c_i) + b,  V(rho2) = 1 + a1 rho2 + a2 rho2^2.
  struct Block {
    double x, y, rr, ri;  // means; rho^2 at c_r and c_i
  };
  std::vector<Block> blocks;
  for (const BlockMean& m : BlockMeans()) {
    const Eigen::Vector3d ci = G * Eigen::Vector3d(m.u, m.v, 1.0);
    if (!(ci.z() > 1e-9)) continue;
    blocks.push_back({m.x, m.y, Rho2(m.u, m.v), Rho2(ci.x() / ci.z(), ci.y() / ci.z())});
  }
  if (blocks.size() < 16) return false;
  auto V = [](double rho2, const Eigen::Vector2d& a) { return 1 + a.x() * rho2 + a.y() * rho2 * rho2; };
  // Start: the last frame's falloff, gain 1 and the median offset after it.
  Eigen::Vector2d a = vignetting_;
  double g = 1, b;
  {
    std::vector<double> off;
    for (const Block& k : blocks) off.push_back(k.y - k.x * V(k.rr, a) / V(k.ri, a));
    b = Median(std::move(off));
  }
  // A weak prior holds (a1, a2) at the last frame's where the blocks do not
  // see them (a hovering camera: c_i = c_r, every ratio 1) [grey^2 per unit^2].
  // Each frame fits its own: accumulating the frames' information instead
  // locks in the first frames' fit, made before gamma settles, which then
  // biases gamma (on a clean flight depth error rose 10 %).
  constexpr double kPriorInformation = 1.0;
  const Eigen::Vector2d a_prior = vignetting_;
  std::vector<double> res(blocks.size());
  for (int iter = 0; iter < 6; ++iter) {
    for (size_t k = 0; k < blocks.size(); ++k) {
      const Block& B = blocks[k];
      res[k] = g * B.x * V(B.rr, a) / V(B.ri, a) + b - B.y;
    }
    std::vector<double> abs_res(res.size());
    for (size_t k = 0; k < res.size(); ++k) abs_res[k] = std::abs(res[k]);
    const double cut = 3 * 1.4826 * std::max(Median(std::move(abs_res)), 0.1);
    Eigen::Matrix4d H = Eigen::Matrix4d::Zero();
    Eigen::Vector4d rhs = Eigen::Vector4d::Zero();
    int used = 0;
    for (size_t k = 0; k < blocks.size(); ++k) {
      if (std::abs(res[k]) > cut) continue;  // occluded or moving: not the lens
      const Block& B = blocks[k];
      const double vr = V(B.rr, a), vi = V(B.ri, a), ratio = vr / vi;
      Eigen::Vector4d J;
      J << B.x * ratio, 1.0, g * B.x * (B.rr * vi - B.ri * vr) / (vi * vi),
          g * B.x * (B.rr * B.rr * vi - B.ri * B.ri * vr) / (vi * vi);
      H += J * J.transpose();
      rhs -= J * res[k];
      ++used;
    }
    if (used < 16) return false;
    H(2, 2) += kPriorInformation;
    H(3, 3) += kPriorInformation;
    rhs.tail<2>() -= kPriorInformation * (a - a_prior);
    const Eigen::Vector4d step = H.ldlt().solve(rhs);
    if (!step.allFinite()) return false;
    g += step(0);
    b += step(1);
    a += step.tail<2>();
    if (step.norm() < 1e-6) break;
  }
  // Plausible: a positive gain within the old limits, and a falloff that
  // stays between 5 % and 120 % of the centre's everywhere in the image.
  bool plausible = g > 0.2 && g < 5 && std::isfinite(b) && a.allFinite();
  for (double rho2 = 0; plausible && rho2 <= 1.0 + 1e-9; rho2 += 0.05) {
    plausible = V(rho2, a) > 0.05 && V(rho2, a) < 1.2;
  }
  if (!plausible) return false;
  *gain = g;
  *bias = b;
  vignetting_ = a;
  return true;
}

void PlanarParallax::ApplyVignetting(const Eigen::Matrix3d& G, int threads) {
  const int w = width_, h = height_;
  Scratch& sc = scratch_;
  const Eigen::Vector2d a = vignetting_;
  // J's share of the frame's gradient: all of it, half (ESM) or none.
  const double frame_share = options_.gradient == Options::Gradient::kFrame ? 1.0
                             : options_.gradient == Options::Gradient::kEsm ? 0.5
                                                                              : 0.0;
  ParallelFor(0, h, threads, [&](int v) {
    const size_t row = static_cast<size_t>(v) * w;
    for (int u = 0; u < w; ++u) {
      if (!sc.valid[row + u]) continue;
      const Eigen::Vector3d ci = G * Eigen::Vector3d(u, v, 1.0);
      const double rr = Rho2(u, v), ri = Rho2(ci.x() / ci.z(), ci.y() / ci.z());
      const double ratio = (1 + a.x() * rr + a.y() * rr * rr) / (1 + a.x() * ri + a.y() * ri * ri);
      sc.iw[row + u] = static_cast<float>(sc.iw[row + u] * ratio);
      // J = share x (frame gradient) + (1 - share) x (reference gradient); the
      // frame's is scaled with its samples, the reference's (already the
      // corrected frame's, once matched) is not.
      sc.jraw[row + u] = static_cast<float>(sc.jraw[row + u] * (frame_share * ratio + (1 - frame_share)));
    }
  });
}

// This frame's residual sigma against each pixel's current intensity
// estimate: robust, from a histogram of |r| on a subsample.
double PlanarParallax::ResidualSigma(float gain, float bias, int threads) const {
  const int w = width_, h = height_;
  const Scratch& sc = scratch_;
  std::vector<std::vector<uint32_t>> hists(threads, std::vector<uint32_t>(16 * 64, 0));
  const int chunk = (h + threads - 1) / threads;
  ParallelFor(0, threads, threads, [&](int t) {
    auto& hist = hists[t];
    for (int v = t * chunk; v < std::min(h, (t + 1) * chunk); ++v) {
      // Every other pixel of every fourth row (38 k samples at 640x480) is
      // plenty for a robust sigma; pass 2 computes every pixel's residual itself.
      if (v % 4) continue;
      const float* __restrict ref = ref_.ptr<float>(v);
      const float *__restrict psw = sw_.ptr<float>(v), *__restrict psj = sj_.ptr<float>(v),
                  *__restrict psy = sy_.ptr<float>(v), *__restrict gam = gamma_.ptr<float>(v);
      const float* __restrict iwr = &sc.iw[static_cast<size_t>(v) * w];
      const uint8_t* val = &sc.valid[static_cast<size_t>(v) * w];
      for (int u = 0; u < w; u += 2) {
        if (!val[u]) continue;
        const float mu = ref[u] + (psy[u] + psj[u] * gam[u]) / psw[u];
        ++hist[std::min(static_cast<int>(std::abs(gain * iwr[u] + bias - mu) * 16), 16 * 64 - 1)];
      }
    }
  });
  for (int t = 1; t < threads; ++t)
    for (size_t b = 0; b < hists[0].size(); ++b) hists[0][b] += hists[t][b];
  uint64_t count = 0;
  for (uint32_t c : hists[0]) count += c;
  return RobustSigma(hists[0], count);
}

// Pass 2: fold the frame into the per-pixel sums and form the centred
// information a = Sjj - Sj^2/Sw and linear term b = Sjy - Sj Sy / Sw
// (branch-free: invalid pixels carry rho = 0); window-sum them; the
// Gauss-Newton update gamma = -B / A, and this frame's residual after it.
void PlanarParallax::FoldAndUpdate(float gain, float bias, float huber, float gross, int threads) {
  const int w = width_, h = height_;
  Scratch& sc = scratch_;
  sc.r.resize(static_cast<size_t>(w) * h);
  sc.a.create(h, w, CV_32F);
  sc.b.create(h, w, CV_32F);
  sc.rho.create(h, w, CV_32F);
  ParallelFor(0, h, threads, [&](int v) {
    float *__restrict pa = sc.a.ptr<float>(v), *__restrict pb = sc.b.ptr<float>(v), *__restrict pr = sc.rho.ptr<float>(v);
    float *__restrict psw = sw_.ptr<float>(v), *__restrict psj = sj_.ptr<float>(v), *__restrict psjj = sjj_.ptr<float>(v),
          *__restrict psy = sy_.ptr<float>(v), *__restrict psjy = sjy_.ptr<float>(v);
    const float *__restrict gam = gamma_.ptr<float>(v), *__restrict ref = ref_.ptr<float>(v);
    float* __restrict jr = &sc.jraw[static_cast<size_t>(v) * w];
    const float* __restrict iwr = &sc.iw[static_cast<size_t>(v) * w];
    float* __restrict rr = &sc.r[static_cast<size_t>(v) * w];
    const uint8_t* __restrict val = &sc.valid[static_cast<size_t>(v) * w];
    FoldRow(w, gain, bias, huber, gross, val, ref, gam, iwr, jr, rr, psw, psj, psjj, psy, psjy, pa, pb, pr);
  });
  BoxSum2(sc.a, sc.b, options_.window_radius, &A_, &sc.box_b);
  const float prior = static_cast<float>(options_.prior_information);
  ParallelFor(0, h, threads, [&](int v) {
    const float *__restrict pA = A_.ptr<float>(v), *__restrict pB = sc.box_b.ptr<float>(v), *__restrict rho = sc.rho.ptr<float>(v);
    float* __restrict gam = gamma_.ptr<float>(v);
    float* __restrict pp = sr2_.ptr<float>(v);
    const float *__restrict rr = &sc.r[static_cast<size_t>(v) * w], *__restrict jr = &sc.jraw[static_cast<size_t>(v) * w];
    UpdateRow(w, prior, pA, pB, rho, rr, jr, gam, pp);
  });
}

cv::Mat PlanarParallax::Textured(const FilterOptions& f) const {
  if (!have_reference_) return cv::Mat::zeros(height_, width_, CV_8U);
  // The window-mean squared reference gradient against what noise alone
  // gives (Sobel/8 per axis: 12/64 sigma^2 each).
  const int ksize = 2 * options_.window_radius + 1;
  cv::Mat g2, texture;
  cv::magnitude(ref_gx_, ref_gy_, g2);
  cv::multiply(g2, g2, g2);
  cv::boxFilter(g2, texture, CV_32F, {ksize, ksize}, {-1, -1}, true, cv::BORDER_REPLICATE);
  const double min_texture = f.min_texture_snr * 2 * (12.0 / 64.0) * noise_sigma() * noise_sigma();
  cv::Mat out;
  cv::compare(texture, min_texture, out, cv::CMP_GE);
  return out / 255;
}

PlanarParallax::Estimate PlanarParallax::Current(const FilterOptions& f) const {
  const int w = width_, h = height_;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  Estimate est;
  est.gamma = gamma_.clone();
  est.depth = cv::Mat(h, w, CV_32F, cv::Scalar(nan));
  est.depth_sigma = cv::Mat(h, w, CV_32F, cv::Scalar(nan));
  est.known = cv::Mat::zeros(h, w, CV_8U);
  est.edge = cv::Mat::zeros(h, w, CV_8U);
  if (!have_reference_ || frames_ == 0) return est;
  const int ksize = 2 * options_.window_radius + 1;
  // Window mean of the per-pixel mean robust squared residual.
  cv::Mat mean_r2, res2;
  cv::divide(sr2_, sw_, mean_r2);
  cv::boxFilter(mean_r2, res2, CV_32F, {ksize, ksize}, {-1, -1}, true, cv::BORDER_REPLICATE);
  cv::Mat med;
  cv::medianBlur(gamma_, med, 3);
  const cv::Mat textured = Textured(f);
  // Every sample's noise enters once: var(gamma) = sigma_w^2 / A. A single
  // interpolated sample has kInterpolatedNoise sigma^2, but neighbouring
  // pixels' interpolations share raw pixels, so over the window sum they add
  // up to the raw variance: sigma_w = sigma (9/4 times the per-sample value).
  const double sigma_w = noise_sigma();
  const double sigma_r = noise_sigma() * std::sqrt(kInterpolatedNoise * (1 + 1.0 / (frames_ + 1)));
  const double d = plane_.d;
  const Eigen::Vector3d N = plane_.N;
  const RelativeMotion last = RelativeMotionBetween(world_from_ref_, world_from_last_);
  const Eigen::Vector3d c_last = -last.R.transpose() * last.T;  // last camera centre in the reference frame
  const double cos_min_parallax = std::cos(f.min_parallax_deg * M_PI / 180);
  const float prior = static_cast<float>(options_.prior_information);
  // The a-posteriori variance factor of each window (Foerstner's
  // sigma_0^2 = r'Wr / dof, per window instead of per image): its robust
  // residuals over every frame against what image noise alone leaves
  // (sigma_r). Noise is estimated over the whole image, where smooth ground
  // dominates; interpolation and aliasing error grows with the texture's
  // curvature, blur and sampling differences between frames with the
  // local texture, so the windows that carry the most information are the
  // ones whose residuals exceed noise. Never below 1: a window that fits
  // better than noise is luck, not information. The residual gate bounds it
  // (max_residual_sigmas^2).
  auto variance_factor = [&](float window_r2) {
    return options_.residual_variance_factor ? std::max(1.0, window_r2 / (sigma_r * sigma_r)) : 1.0;
  };
  // Pass 1: depth and sigma wherever gamma is determined at all (texture,
  // information, in front, variance and parallax gates); the rest stays NaN.
  cv::Mat determined = cv::Mat::zeros(h, w, CV_8U);
  for (int v = 0; v < h; ++v) {
    const uint8_t* ptex = textured.ptr<uint8_t>(v);
    const float *pA = A_.ptr<float>(v), *pg = gamma_.ptr<float>(v), *pr = res2.ptr<float>(v);
    float *pd = est.depth.ptr<float>(v), *ps = est.depth_sigma.ptr<float>(v);
    uint8_t* pdet = determined.ptr<uint8_t>(v);
    for (int u = 0; u < w; ++u) {
      const double info = pA[u] + prior;
      if (!(pA[u] > 0) || !(info > 0) || !ptex[u]) continue;
      const double var_g = sigma_w * sigma_w * variance_factor(pr[u]) / info;
      const Eigen::Vector3d x = K_inv_ * Eigen::Vector3d(u, v, 1);
      const double denom = N.dot(x) - pg[u];
      if (!(denom < -1e-6)) continue;  // behind the camera or at infinity
      const double z = -d / denom;
      const double sigma_z = z * z / d * std::sqrt(var_g);
      if (!std::isfinite(z) || !std::isfinite(sigma_z)) continue;
      if (sigma_z / z > f.max_rel_sigma) continue;  // variance gate
      const Eigen::Vector3d X = z * x;
      const Eigen::Vector3d to_last = X - c_last;
      if (X.dot(to_last) / (X.norm() * to_last.norm()) > cos_min_parallax) continue;  // minimum parallax
      pd[u] = static_cast<float>(z);
      ps[u] = static_cast<float>(sigma_z);
      pdet[u] = 255;
    }
  }
  // Discontinuity gate: gamma's range over the window's determined pixels,
  // as height (h = gamma z).
  cv::Mat gmax, gmin;
  if (f.max_window_relief_m > 0) {
    cv::Mat hi(h, w, CV_32F, cv::Scalar(-std::numeric_limits<float>::max()));
    cv::Mat lo(h, w, CV_32F, cv::Scalar(std::numeric_limits<float>::max()));
    gamma_.copyTo(hi, determined);
    gamma_.copyTo(lo, determined);
    const cv::Mat box = cv::getStructuringElement(cv::MORPH_RECT, {ksize, ksize});
    cv::dilate(hi, gmax, box, {-1, -1}, 1, cv::BORDER_CONSTANT, cv::Scalar(-std::numeric_limits<float>::max()));
    cv::erode(lo, gmin, box, {-1, -1}, 1, cv::BORDER_CONSTANT, cv::Scalar(std::numeric_limits<float>::max()));
  }
  // Pass 2: edges, then the residual and spatial-consistency gates.
  for (int v = 0; v < h; ++v) {
    const uint8_t* pdet = determined.ptr<uint8_t>(v);
    const float *pA = A_.ptr<float>(v), *pg = gamma_.ptr<float>(v), *pm = med.ptr<float>(v), *pr = res2.ptr<float>(v);
    float *pd = est.depth.ptr<float>(v), *ps = est.depth_sigma.ptr<float>(v);
    uint8_t *pk = est.known.ptr<uint8_t>(v), *pe = est.edge.ptr<uint8_t>(v);
    const float* pgmax = gmax.empty() ? nullptr : gmax.ptr<float>(v);
    const float* pgmin = gmin.empty() ? nullptr : gmin.ptr<float>(v);
    for (int u = 0; u < w; ++u) {
      if (!pdet[u]) continue;
      const double var_g = sigma_w * sigma_w * variance_factor(pr[u]) / (pA[u] + prior);
      bool pass = true;
      // (the range of the window's noisy estimates alone reaches a few sigma)
      if (pgmax && (static_cast<double>(pgmax[u]) - pgmin[u]) * pd[u] > f.max_window_relief_m + 4 * ps[u]) {
        pe[u] = 255;  // straddles a discontinuity: obstacle evidence, no depth
        pass = false;
      }
      pass = pass && std::sqrt(pr[u]) <= f.max_residual_sigmas * sigma_r;  // residual gate
      pass = pass && std::abs(pg[u] - pm[u]) <= f.max_median_sigmas * std::sqrt(var_g) + 1e-6 * std::abs(pg[u]);  // spatial
      if (pass) {
        pk[u] = 255;
      } else {
        pd[u] = ps[u] = nan;
      }
    }
  }
  // A window overlapping a straddling one shares part of its rim: its gamma
  // is pulled by the other side though its own range stays under the gate
  // (on seq60, cells within a window of an edge held most of the map's
  // gross height errors). Those pixels give no depth either.
  if (f.max_window_relief_m > 0 && cv::countNonZero(est.edge) > 0) {
    cv::Mat near;
    cv::dilate(est.edge, near, cv::getStructuringElement(cv::MORPH_RECT, {ksize, ksize}));
    for (int v = 0; v < h; ++v) {
      const uint8_t *pn = near.ptr<uint8_t>(v), *pe = est.edge.ptr<uint8_t>(v);
      uint8_t* pk = est.known.ptr<uint8_t>(v);
      float *pd = est.depth.ptr<float>(v), *ps = est.depth_sigma.ptr<float>(v);
      for (int u = 0; u < w; ++u) {
        if (pn[u] && !pe[u] && pk[u]) {
          pk[u] = 0;
          pd[u] = ps[u] = nan;
        }
      }
    }
  }
  if (options_.fine_window_radius >= 0) FineReadout(est, sigma_w, variance_factor, mean_r2);
  return est;
}

// The fine read-out: each pixel's own quadratic cost, a = Sjj - Sj^2/Sw and
// b = Sjy - Sj Sy/Sw (as FoldRow forms them, accumulated over every frame at
// the window estimate's linearisation points), summed over the finer
// window: gamma_f = -B_f / (A_f + prior), var = sigma_w^2 vf / (A_f + prior)
// with vf the fine window's own a-posteriori variance factor. Where the
// terrain is smooth it is the window estimate with more noise; over a rock
// it follows the rock (2r+1)/(2f+1) times more closely.
void PlanarParallax::FineReadout(Estimate& est, double sigma_w, const std::function<double(float)>& variance_factor,
                                 const cv::Mat& mean_r2) const {
  const int w = width_, h = height_;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  cv::Mat a(h, w, CV_32F), b(h, w, CV_32F);
  for (int v = 0; v < h; ++v) {
    const float *psw = sw_.ptr<float>(v), *psj = sj_.ptr<float>(v), *psjj = sjj_.ptr<float>(v), *psy = sy_.ptr<float>(v),
                *psjy = sjy_.ptr<float>(v);
    float *pa = a.ptr<float>(v), *pb = b.ptr<float>(v);
    for (int u = 0; u < w; ++u) {
      const float inv_sw = 1.0f / psw[u];
      pa[u] = psjj[u] - psj[u] * psj[u] * inv_sw;
      pb[u] = psjy[u] - psj[u] * psy[u] * inv_sw;
    }
  }
  cv::Mat A, B, res2;
  BoxSum2(a, b, options_.fine_window_radius, &A, &B);
  const int k = 2 * options_.fine_window_radius + 1;
  cv::boxFilter(mean_r2, res2, CV_32F, {k, k}, {-1, -1}, true, cv::BORDER_REPLICATE);
  est.depth_fine = cv::Mat(h, w, CV_32F, cv::Scalar(nan));
  est.depth_fine_sigma = cv::Mat(h, w, CV_32F, cv::Scalar(nan));
  const double prior = options_.prior_information, d = plane_.d;
  for (int v = 0; v < h; ++v) {
    const uint8_t* pk = est.known.ptr<uint8_t>(v);
    const float *pA = A.ptr<float>(v), *pB = B.ptr<float>(v), *pr = res2.ptr<float>(v);
    float *pd = est.depth_fine.ptr<float>(v), *ps = est.depth_fine_sigma.ptr<float>(v);
    for (int u = 0; u < w; ++u) {
      if (!pk[u]) continue;
      const double info = pA[u] + prior;
      if (!(info > 0)) continue;
      const double g = -pB[u] / info;
      const Eigen::Vector3d x = K_inv_ * Eigen::Vector3d(u, v, 1);
      const double denom = plane_.N.dot(x) - g;
      if (!(denom < -1e-6)) continue;
      const double z = -d / denom;
      const double sigma_z = z * z / d * std::sqrt(sigma_w * sigma_w * variance_factor(pr[u]) / info);
      if (!std::isfinite(z) || !std::isfinite(sigma_z)) continue;
      pd[u] = static_cast<float>(z);
      ps[u] = static_cast<float>(sigma_z);
    }
  }
}

PointBatch PlanarParallax::Points(const FilterOptions& f) const {
  PointBatch batch;
  batch.reference_sequence = sequence_;
  batch.timestamp = timestamp_;
  const Estimate est = Current(f);
  const Eigen::Matrix3d& R = world_from_ref_.R;
  const double f_pix = std::sqrt(K_(0, 0) * K_(1, 1));
  for (int v = 0; v < height_; ++v) {
    const uint8_t *pk = est.known.ptr<uint8_t>(v), *pe = est.edge.ptr<uint8_t>(v);
    const float *pd = est.depth.ptr<float>(v), *ps = est.depth_sigma.ptr<float>(v), *pi = ref_.ptr<float>(v),
                *pg = gamma_.ptr<float>(v);
    for (int u = 0; u < width_; ++u) {
      if (!pk[u] && !pe[u]) continue;
      const Eigen::Vector3d x = K_inv_ * Eigen::Vector3d(u, v, 1);
      if (pe[u]) {  // obstacle evidence where the window's depth is placed
        const double z = -plane_.d / (plane_.N.dot(x) - pg[u]);
        const Eigen::Vector3d ray = R * x;
        TerrainPoint p;
        p.xyz = (world_from_ref_ * (z * x)).cast<float>();
        p.var_z = 1;
        p.edge = true;
        p.footprint_m = static_cast<float>(z * x.norm() / f_pix / std::max(std::abs(ray.z()) / ray.norm(), 0.05));
        batch.points.push_back(p);
        continue;
      }
      const Eigen::Vector3d X = world_from_ref_ * (pd[u] * x);
      // Appendix 3.A: cov(X) = J var J^T with J along the ray; here via sigma_z.
      const double vz = (R * x).z() * ps[u];
      TerrainPoint p;
      p.xyz = X.cast<float>();
      p.var_z = static_cast<float>(vz * vz);
      if (!est.depth_fine.empty()) {
        const float zf = est.depth_fine.at<float>(v, u), sf = est.depth_fine_sigma.at<float>(v, u);
        if (std::isfinite(zf) && std::isfinite(sf)) {
          const double vf = (R * x).z() * sf;
          p.z_fine = static_cast<float>((world_from_ref_ * (zf * x)).z());
          p.var_z_fine = static_cast<float>(vf * vf);
        }
      }
      // The pixel on level ground: range / f, stretched by the ray's slant.
      const Eigen::Vector3d ray = R * x;
      p.footprint_m = static_cast<float>(pd[u] * x.norm() / f_pix / std::max(std::abs(ray.z()) / ray.norm(), 0.05));
      // The read-out kernels: a box of the window's pixels (variance
      // (2r+1)^2 / 12 px^2), the pixel's own box (1/12) and the blur.
      auto kernel = [&](int radius) {
        const double w = 2.0 * radius + 1;
        return static_cast<float>(p.footprint_m * std::sqrt((w * w + 1) / 12 + options_.psf_sigma_px * options_.psf_sigma_px));
      };
      p.kernel_m = kernel(options_.window_radius);
      if (p.var_z_fine > 0) p.kernel_fine_m = kernel(options_.fine_window_radius);
      p.appearance = static_cast<float>(std::clamp(pi[u] / full_scale_, 0.0, 1.0));
      batch.points.push_back(p);
    }
  }
  return batch;
}

}  // namespace touchdown::depth
