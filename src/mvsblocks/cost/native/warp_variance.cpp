// The variance cost volume in one pass: every source view is sampled at every hypothesis and added
// straight into the running sum and sum of squares of each pixel; no warped volume is ever stored.
//
// Layouts (float32, channels innermost):
//   ref       [b * ref_sb + k * C + c]                   reference features, k = h * W + w
//   src[s]    [b * src_sb + (y * Ws + x) * C + c]        source view s, channels-last
//   rays[s]   [b * rays_sb + a * HW + k]                 M p of every reference pixel (a = x, y, z)
//   trans  [(b * S + s) * 3 + a]                         t of src_T_ref
//   depth  [b * dep_sb + d * dep_sd + k * dep_sk]        hypotheses (dep_sk = 0 for planes)
//   out    [b * out_sb + d * out_sd + k * C + c]         the variance, channels-last per plane
//
// Numerics follow the official code operation by operation (and the file is compiled without
// floating-point contraction): the grid is (r d + t) / z / half - 1 with points at or behind the
// source camera moved to 3, the bilinear sample is grid_sample's (align_corners=True, zero padding):
// ((nw v + ne v) + sw v) + se v, and the variance is sum(x^2) / V - (sum(x) / V)^2, clamped at 0.
#include <cmath>
#include <cstdint>
#include <vector>

namespace {

// Bilinear weights and corner offsets of one source view along one reference row (vectorisable).
// `inside` (nullable): 1 where the point is in front of the source and within [-1 - 1e-6, 1 + 1e-6] on both
// grid axes (mvsblocks.geometry.homography_grid.inside_mask), else 0.
void row_coordinates(const float* ray, int64_t HW, const float* t, const float* depth, int64_t dep_sk, int64_t W,
                     float half_w, float half_h, float eps, float* ix, float* iy, float* inside = nullptr) {
  const float edge = 1.0f + 1e-6f;
  for (int64_t w = 0; w < W; ++w) {
    const float dep = depth[w * dep_sk];
    const float pz = ray[2 * HW + w] * dep + t[2];
    const float px = ray[w] * dep + t[0];
    const float py = ray[HW + w] * dep + t[1];
    const bool front = pz > eps;
    const float z = front ? pz : 1.0f;
    const float gx = front ? px / z / half_w - 1.0f : 3.0f;
    const float gy = front ? py / z / half_h - 1.0f : 3.0f;
    ix[w] = (gx + 1.0f) * half_w;
    iy[w] = (gy + 1.0f) * half_h;
    if (inside != nullptr) inside[w] = (std::fabs(gx) <= edge && std::fabs(gy) <= edge) ? 1.0f : 0.0f;
  }
}

// The four bilinear corners of a sample at (ix, iy): grid_sample's weights (align_corners=True, zero
// padding) and the corners' C-vectors, `outside` for a corner beyond the image (zeros to read, a
// scratch row to write).
struct Corners {
  float weight[4];
  int64_t offset[4];  // -1: outside the image
};

inline Corners corners_of(float ix, float iy, int64_t Hs, int64_t Ws, int64_t C) {
  Corners k = {{0.0f, 0.0f, 0.0f, 0.0f}, {-1, -1, -1, -1}};
  const float x_w = std::floor(ix), y_n = std::floor(iy);
  // beyond one pixel outside the image every corner is padding (this also keeps the casts defined)
  if (!(x_w > -2.0f && x_w < static_cast<float>(Ws) + 1.0f && y_n > -2.0f && y_n < static_cast<float>(Hs) + 1.0f)) {
    return k;
  }
  const float we = ix - x_w, ea = 1.0f - we, no = iy - y_n, so = 1.0f - no;
  k.weight[0] = so * ea;
  k.weight[1] = so * we;
  k.weight[2] = no * ea;
  k.weight[3] = no * we;
  const int64_t x0 = static_cast<int64_t>(x_w), y0 = static_cast<int64_t>(y_n);
  const bool west = x0 >= 0 && x0 < Ws, east = x0 + 1 >= 0 && x0 + 1 < Ws;
  const bool north = y0 >= 0 && y0 < Hs, south = y0 + 1 >= 0 && y0 + 1 < Hs;
  if (north && west) k.offset[0] = (y0 * Ws + x0) * C;
  if (north && east) k.offset[1] = (y0 * Ws + x0 + 1) * C;
  if (south && west) k.offset[2] = ((y0 + 1) * Ws + x0) * C;
  if (south && east) k.offset[3] = ((y0 + 1) * Ws + x0 + 1) * C;
  return k;
}

// The bilinear sample (C channels) at the corners `k` of the source `base`: grid_sample's sum order.
inline void sample(const Corners& k, const float* base, const float* zeros, int64_t C, float* x) {
  const float* a = k.offset[0] < 0 ? zeros : base + k.offset[0];
  const float* b = k.offset[1] < 0 ? zeros : base + k.offset[1];
  const float* c3 = k.offset[2] < 0 ? zeros : base + k.offset[2];
  const float* d = k.offset[3] < 0 ? zeros : base + k.offset[3];
  const float nw = k.weight[0], ne = k.weight[1], sw = k.weight[2], se = k.weight[3];
#pragma omp simd
  for (int64_t c = 0; c < C; ++c) x[c] = ((a[c] * nw + b[c] * ne) + c3[c] * sw) + d[c] * se;
}

// Add one source view's samples along a row into the running sums (C-vectors, channels innermost).
void row_accumulate(const float* base, int64_t Hs, int64_t Ws, int64_t C, int64_t W, const float* ix,
                    const float* iy, const float* zeros, float* x, float* total, float* square) {
  for (int64_t w = 0; w < W; ++w) {
    sample(corners_of(ix[w], iy[w], Hs, Ws, C), base, zeros, C, x);
    float* tot = total + w * C;
    float* sq = square + w * C;
#pragma omp simd
    for (int64_t c = 0; c < C; ++c) {
      tot[c] = tot[c] + x[c];
      sq[c] = sq[c] + x[c] * x[c];
    }
  }
}

// The gradient of one source view along a row: each sample's (x - mean) g, g the incoming gradient where
// the clamp passed it, scattered to its corners as grid_sample's backward does (nw, ne, sw, se in turn).
void row_scatter(const float* base, float* grad_base, int64_t Hs, int64_t Ws, int64_t C, int64_t W, const float* ix,
                 const float* iy, const float* zeros, float* sink, float* x, const float* grad, const float* mean,
                 const uint8_t* unclamped) {
  for (int64_t w = 0; w < W; ++w) {
    const Corners k = corners_of(ix[w], iy[w], Hs, Ws, C);
    sample(k, base, zeros, C, x);
    const float* g = grad + w * C;
    const float* m = mean + w * C;
    const uint8_t* u = unclamped + w * C;
#pragma omp simd
    for (int64_t c = 0; c < C; ++c) x[c] = (x[c] - m[c]) * (u[c] ? g[c] : 0.0f);
    for (int q = 0; q < 4; ++q) {
      float* target = k.offset[q] < 0 ? sink : grad_base + k.offset[q];
      const float weight = k.weight[q];
#pragma omp simd
      for (int64_t c = 0; c < C; ++c) target[c] = target[c] + weight * x[c];
    }
  }
}

// One cost volume's inputs and output (the layouts of the file's header), shared by its row kernels.
struct Sweep {
  const float* ref;
  int64_t ref_sb;
  const float* const* src;
  int64_t src_sb;
  const float* const* rays;
  int64_t rays_sb;
  const float* trans;
  const float* depth;
  int64_t dep_sb, dep_sd, dep_sk;
  float* out;
  int64_t out_sb, out_sd;
  int64_t S, C, H, W, Hs, Ws, D;
  float half_w, half_h, eps;

  // Rows [row_begin, row_end) of the volume (row = (b D + d) H + h): the variance (with, for training, the
  // mean and the clamp mask), or the view-weighted variance (see its definition).
  void variance_rows(float* mean_out, uint8_t* unclamped, int64_t row_begin, int64_t row_end) const;
  void view_weighted_rows(float temperature, int64_t row_begin, int64_t row_end) const;
};

void Sweep::variance_rows(float* mean_out, uint8_t* unclamped, int64_t row_begin, int64_t row_end) const {
  const int64_t HW = H * W;
  const float views = static_cast<float>(S + 1);
  std::vector<float> buffer(2 * W * C + 2 * C + 2 * W, 0.0f);
  float* total = buffer.data();
  float* square = total + W * C;
  const float* zeros = square + W * C;  // the sample of a corner outside the source image
  float* x = square + W * C + C;
  float* ix = x + C;
  float* iy = ix + W;
  for (int64_t row = row_begin; row < row_end; ++row) {
    const int64_t b = row / (D * H), d = (row / H) % D, h = row % H;
    const float* r = ref + b * ref_sb + h * W * C;
#pragma omp simd
    for (int64_t i = 0; i < W * C; ++i) {
      total[i] = r[i];
      square[i] = r[i] * r[i];
    }
    const float* dep = depth + b * dep_sb + d * dep_sd + h * W * dep_sk;
    for (int64_t s = 0; s < S; ++s) {
      row_coordinates(rays[s] + b * rays_sb + h * W, HW, trans + (b * S + s) * 3, dep, dep_sk, W, half_w, half_h,
                      eps, ix, iy);
      row_accumulate(src[s] + b * src_sb, Hs, Ws, C, W, ix, iy, zeros, x, total, square);
    }
    float* o = out + b * out_sb + d * out_sd + h * W * C;
    if (mean_out == nullptr) {
#pragma omp simd
      for (int64_t i = 0; i < W * C; ++i) {
        const float mean = total[i] / views;
        const float variance = square[i] / views - mean * mean;
        o[i] = variance < 0.0f ? 0.0f : variance;
      }
    } else {
      float* mo = mean_out + b * out_sb + d * out_sd + h * W * C;
      uint8_t* u = unclamped + b * out_sb + d * out_sd + h * W * C;
#pragma omp simd
      for (int64_t i = 0; i < W * C; ++i) {
        const float mean = total[i] / views;
        const float variance = square[i] / views - mean * mean;
        mo[i] = mean;
        u[i] = variance >= 0.0f;
        o[i] = variance < 0.0f ? 0.0f : variance;
      }
    }
  }
}

// The view-weighted variance (mvsblocks.cost.view_weighted_variance_aggregation) in one pass, without
// autograd: per pixel every source's sample is kept (S C floats), each seeing source weighted by
// exp(-(e_v - e_best) / (T mean e)) renormalised to the count of seeing sources, e_v = mean_c (x_v - x_0)^2.
// A source sees a sample in front of it (z > eps) with both grid coordinates within [-1 - 1e-6, 1 + 1e-6].
void Sweep::view_weighted_rows(float temperature, int64_t row_begin, int64_t row_end) const {
  const int64_t HW = H * W;
  const float views = static_cast<float>(S + 1);
  const float tiny = 1.17549435e-38f;  // torch.finfo(float32).tiny
  std::vector<float> buffer(S * C + C + 3 * S * W + 2 * S, 0.0f);
  float* xs = buffer.data();
  const float* zeros = xs + S * C;
  float* ix = xs + S * C + C;
  float* iy = ix + S * W;
  float* inside = iy + S * W;
  float* errors = inside + S * W;
  float* weights = errors + S;
  for (int64_t row = row_begin; row < row_end; ++row) {
    const int64_t b = row / (D * H), d = (row / H) % D, h = row % H;
    const float* dep = depth + b * dep_sb + d * dep_sd + h * W * dep_sk;
    for (int64_t s = 0; s < S; ++s) {
      row_coordinates(rays[s] + b * rays_sb + h * W, HW, trans + (b * S + s) * 3, dep, dep_sk, W, half_w, half_h,
                      eps, ix + s * W, iy + s * W, inside + s * W);
    }
    const float* r = ref + b * ref_sb + h * W * C;
    float* o = out + b * out_sb + d * out_sd + h * W * C;
    for (int64_t w = 0; w < W; ++w) {
      const float* x0 = r + w * C;
      float count = 0.0f;
      for (int64_t s = 0; s < S; ++s) {
        float* x = xs + s * C;
        sample(corners_of(ix[s * W + w], iy[s * W + w], Hs, Ws, C), src[s] + b * src_sb, zeros, C, x);
        float e = 0.0f;
        for (int64_t c = 0; c < C; ++c) e += (x[c] - x0[c]) * (x[c] - x0[c]);
        errors[s] = e / static_cast<float>(C);
        count += inside[s * W + w];
      }
      float error_sum = 0.0f, best = INFINITY;
      for (int64_t s = 0; s < S; ++s) {
        if (inside[s * W + w] > 0.5f) {
          error_sum += errors[s];
          best = errors[s] < best ? errors[s] : best;
        }
      }
      const float mean_error = error_sum / (count > 1.0f ? count : 1.0f);
      float scale = temperature * mean_error;
      scale = scale > tiny ? scale : tiny;
      float raw_sum = 0.0f;
      for (int64_t s = 0; s < S; ++s) {
        const float sees = inside[s * W + w];
        const float shifted = sees > 0.5f ? errors[s] - (count > 0.5f ? best : 0.0f) : 0.0f;
        weights[s] = sees * std::exp(-shifted / scale);
        raw_sum += weights[s];
      }
      const float norm = count / (raw_sum > tiny ? raw_sum : tiny);
      for (int64_t s = 0; s < S; ++s) weights[s] = weights[s] * norm;
      float* oc = o + w * C;
      for (int64_t c = 0; c < C; ++c) {
        float total = x0[c], square = x0[c] * x0[c], weighted = x0[c], weighted_square = x0[c] * x0[c];
        for (int64_t s = 0; s < S; ++s) {
          const float x = xs[s * C + c], sq = x * x;
          total = total + x;
          square = square + sq;
          weighted = weighted + weights[s] * x;
          weighted_square = weighted_square + weights[s] * sq;
        }
        float variance;
        if (count > 0.5f) {
          const float mean = weighted / (count + 1.0f);
          variance = weighted_square / (count + 1.0f) - mean * mean;
        } else {
          const float mean = total / views;
          variance = square / views - mean * mean;
        }
        oc[c] = variance < 0.0f ? 0.0f : variance;
      }
    }
  }
}

}  // namespace

// The variance (weighted = 0) or the view-weighted variance (weighted = 1, with `temperature`) of rows
// [row_begin, row_end) into out. mean_out and unclamped (nullable, the strides of out, variance only): also
// write the mean and where the variance was not negative before the clamp (training keeps both).
extern "C" int mvs_warp_variance_rows(
    const float* ref, int64_t ref_sb,
    const float* const* src, int64_t src_sb,
    const float* const* rays, int64_t rays_sb,
    const float* trans,
    const float* depth, int64_t dep_sb, int64_t dep_sd, int64_t dep_sk,
    float* out, int64_t out_sb, int64_t out_sd, float* mean_out, uint8_t* unclamped,
    int64_t S, int64_t C, int64_t H, int64_t W, int64_t Hs, int64_t Ws, int64_t D,
    float half_w, float half_h, float eps, int64_t weighted, float temperature, int64_t row_begin, int64_t row_end) {
  const Sweep p = {ref, ref_sb, src, src_sb, rays, rays_sb, trans, depth, dep_sb, dep_sd, dep_sk,
                   out, out_sb, out_sd, S, C, H, W, Hs, Ws, D, half_w, half_h, eps};
  if (weighted) {
    p.view_weighted_rows(temperature, row_begin, row_end);
  } else {
    p.variance_rows(mean_out, unclamped, row_begin, row_end);
  }
  return 0;
}

// d Var / d source: for each (source view, batch item) in [item_begin, item_end) (item = s * B + b), every
// sample's (x - mean) g scattered into grad_src[s] (channels-last, zero-initialised, not scaled by 2 / V),
// g the incoming gradient where the clamp passed it (unclamped), else 0. Items own disjoint outputs.
extern "C" int mvs_warp_variance_backward(
    const float* const* src, int64_t src_sb,
    const float* const* rays, int64_t rays_sb,
    const float* trans,
    const float* depth, int64_t dep_sb, int64_t dep_sd, int64_t dep_sk,
    const float* grad, const float* mean, const uint8_t* unclamped, int64_t g_sb, int64_t g_sd,
    float* const* grad_src, int64_t gs_sb,
    int64_t B, int64_t S, int64_t C, int64_t H, int64_t W, int64_t Hs, int64_t Ws, int64_t D,
    float half_w, float half_h, float eps, int64_t item_begin, int64_t item_end) {
  const int64_t HW = H * W;
  std::vector<float> buffer(3 * C + 2 * W, 0.0f);
  const float* zeros = buffer.data();
  float* sink = buffer.data() + C;
  float* centred = sink + C;
  float* ix = centred + C;
  float* iy = ix + W;
  for (int64_t item = item_begin; item < item_end; ++item) {
    const int64_t s = item / B, b = item % B;
    for (int64_t d = 0; d < D; ++d) {
      for (int64_t h = 0; h < H; ++h) {
        const float* dep = depth + b * dep_sb + d * dep_sd + h * W * dep_sk;
        row_coordinates(rays[s] + b * rays_sb + h * W, HW, trans + (b * S + s) * 3, dep, dep_sk, W, half_w, half_h,
                        eps, ix, iy);
        const int64_t plane = b * g_sb + d * g_sd + h * W * C;
        row_scatter(src[s] + b * src_sb, grad_src[s] + b * gs_sb, Hs, Ws, C, W, ix, iy, zeros, sink, centred,
                    grad + plane, mean + plane, unclamped + plane);
      }
    }
  }
  return 0;
}

// d Var / d reference: for each (batch item, row) in [row_begin, row_end) (row = b * H + h), the sum over
// the hypotheses of (ref - mean) g (g masked as above) into grad_ref (channels-last rows, not scaled).
extern "C" int mvs_variance_reference_grad(
    const float* ref, int64_t ref_sb,
    const float* grad, const float* mean, const uint8_t* unclamped, int64_t g_sb, int64_t g_sd,
    float* grad_ref, int64_t gr_sb, int64_t C, int64_t H, int64_t W, int64_t D, int64_t row_begin, int64_t row_end) {
  for (int64_t row = row_begin; row < row_end; ++row) {
    const int64_t b = row / H, h = row % H;
    const float* r = ref + b * ref_sb + h * W * C;
    float* o = grad_ref + b * gr_sb + h * W * C;
    for (int64_t i = 0; i < W * C; ++i) o[i] = 0.0f;
    for (int64_t d = 0; d < D; ++d) {
      const int64_t plane = b * g_sb + d * g_sd + h * W * C;
      const float* g = grad + plane;
      const float* m = mean + plane;
      const uint8_t* u = unclamped + plane;
#pragma omp simd
      for (int64_t i = 0; i < W * C; ++i) o[i] = o[i] + (r[i] - m[i]) * (u[i] ? g[i] : 0.0f);
    }
  }
  return 0;
}
