// The hot loops: per-tile front-to-back compositing and its back-to-front backward.
//
// A tile is 16x16 pixels; one tile row is one 16-float vector (one AVX-512 register or
// two AVX2 registers). A Gaussian is evaluated only on the rows its contributing ellipse
// reaches; every lane runs the same branch-free code (selects instead of branches),
// including the polynomial exp (internal::ExpPoly). Both directions are written with GCC's
// vector extensions (one RowF per tile row). Verified in the assembly:
// scripts/bench_render.sh counts the packed FMAs of this object.
//
// Contraction to FMA: GCC contracts a * b + c by default in C++ (-ffp-contract=fast; only
// ISO C modes turn it off), and this file says so explicitly: the reference tests allow 1e-5.
#pragma GCC optimize("fp-contract=fast")
// The row vectors are passed and returned only between inlined functions
// (this file's and internal::ExpPolyOf), so GCC's note that their ABI depends on the target
// (without -march=native) does not apply.
#pragma GCC diagnostic ignored "-Wpsabi"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

#include <tbb/parallel_for.h>

#include "src/splat/internal.h"

namespace smokegs::splat::internal {

namespace {

constexpr int kT = kTileSize;

struct BlendConsts {
  float pmin;  // -0.5 * sigma_cutoff^2
  float min_alpha, max_alpha, min_T;
};

// Rows [r0, r1] of the tile (origin row y0, ny valid rows) the splat can reach.
inline void RowRange(const Splat& s, int y0, int ny, int& r0, int& r1) {
  const float f0 = std::ceil(std::clamp(s.my - s.ey - 0.5f - y0, 0.0f, float(kT)));
  const float f1 = std::floor(std::clamp(s.my + s.ey - 0.5f - y0, -1.0f, ny - 1.0f));
  r0 = static_cast<int>(f0);
  r1 = static_cast<int>(f1);
}

// The forward walks a tile row by row: a row's state (transmittance, colour, the active
// and last-contributor masks) stays in vector registers across the Gaussians of its list,
// where a Gaussian-by-Gaussian walk over the rows loads and stores it for every
// evaluation (a trained model's source render at 1800x1200: 1.3x faster, 1.08x with the
// depth map; same operations per pixel, same results: README). GCC's
// vector extensions lower a 16-float vector to one AVX-512 register, two AVX2 ones or four
// SSE ones, so the kernel stays portable.
typedef float RowF __attribute__((vector_size(kT * sizeof(float))));
typedef int32_t RowI __attribute__((vector_size(kT * sizeof(int32_t))));
typedef uint32_t RowU __attribute__((vector_size(kT * sizeof(uint32_t))));

inline RowF ExpPolyRow(RowF x) { return ExpPolyOf<RowF, RowI, RowU>(x); }

inline bool AnyLane(RowI m) {
  static_assert(kT == 16);
  m |= __builtin_shufflevector(m, m, 8, 9, 10, 11, 12, 13, 14, 15, 0, 1, 2, 3, 4, 5, 6, 7);
  m |= __builtin_shufflevector(m, m, 4, 5, 6, 7, 0, 1, 2, 3, 12, 13, 14, 15, 8, 9, 10, 11);
  m |= __builtin_shufflevector(m, m, 2, 3, 0, 1, 6, 7, 4, 5, 10, 11, 8, 9, 14, 15, 12, 13);
  m |= __builtin_shufflevector(m, m, 1, 0, 3, 2, 5, 4, 7, 6, 9, 8, 11, 10, 13, 12, 15, 14);
  return m[0] != 0;
}

// One Gaussian's footprint over one tile row, as the forward and the backward both evaluate
// it: the offsets, the Gaussian's exponent and exp, its alpha before and after the clamp,
// and the lanes where it contributes (inside the cut-off, alpha above the minimum).
struct RowFootprint {
  float dy;
  RowF dx, power, e, raw, alpha;
  RowI inside;
};
__attribute__((always_inline)) inline RowFootprint EvalRow(const Splat& s, float pyc, RowF xc, const BlendConsts& k) {
  RowFootprint f;
  f.dy = s.my - pyc;
  const float bdy = s.cb * f.dy, cdy = -0.5f * s.cc * f.dy * f.dy;
  f.dx = s.mx - xc;
  f.power = (-0.5f * s.ca * f.dx - bdy) * f.dx + cdy;
  f.e = ExpPolyRow(f.power);
  f.raw = s.opacity * f.e;
  f.alpha = f.raw < k.max_alpha ? f.raw : RowF{} + k.max_alpha;
  f.inside = (f.power <= 0.0f) & (f.power >= k.pmin) & (f.alpha >= k.min_alpha);
  return f;
}

// One tile row's accumulators. Masks are all-ones lanes (active: not yet terminated).
struct RowState {
  RowF T, Cr, Cg, Cb, Dz, Ws;
  RowI active, last;
};

// One Gaussian over one tile row (selects only, no branch). kDepth: also the depth and
// weight-sum accumulators (off where no loss reads the depth map).
template <bool kDepth>
__attribute__((always_inline)) inline void BlendRow(const Splat& s, float pyc, RowF xc, int32_t jj,
                                                    const BlendConsts& k, RowState& st) {
  const RowFootprint f = EvalRow(s, pyc, xc, k);
  const RowF alpha = f.alpha;
  const RowI ok = st.active & f.inside;
  const RowF Tn = st.T * (1.0f - alpha);
  const RowI stop = ok & (Tn < k.min_T);
  const RowI apply = ok & ~stop;
  const RowF w = apply ? alpha * st.T : RowF{};
  st.Cr += w * s.r;
  st.Cg += w * s.g;
  st.Cb += w * s.b;
  if constexpr (kDepth) {
    st.Dz += w * s.z;
    st.Ws += w;
  }
  st.T = apply ? Tn : st.T;
  st.last = apply ? RowI{} + jj : st.last;
  st.active = stop ? RowI{} : st.active;
}

// Termination is only checked every kCheckEvery entries of a row's list: evaluating a
// finished row is harmless (the active mask keeps it exact), checking costs a reduction.
constexpr uint32_t kCheckEvery = 8;
constexpr uint32_t kPrefetch = 8;

constexpr uint32_t kBatch = 64;  // list entries whose row lists are built at a time

template <bool kDepth>
void BlendTile(RasterContext& ctx, int tile, const BlendConsts& k) {
  const Camera& cam = ctx.camera;
  const int tx = tile % ctx.tiles_x, ty = tile / ctx.tiles_x;
  const int x0 = tx * kT, y0 = ty * kT;
  const int nx = std::min(kT, cam.width - x0), ny = std::min(kT, cam.height - y0);
  const uint32_t begin = ctx.tile_start[tile], count = ctx.tile_start[tile + 1] - begin;
  const uint32_t* list = ctx.tile_list.data() + begin;
  const Splat* splats = ctx.splats.data();
  RowF xc;
  RowI lane;
  for (int x = 0; x < kT; ++x) xc[x] = x0 + x + 0.5f, lane[x] = x;
  RowState state[kT];
  bool row_on[kT];
  int rows_on = 0;
  for (int r = 0; r < kT; ++r) {
    state[r] = {RowF{} + 1.0f, RowF{}, RowF{}, RowF{}, RowF{}, RowF{}, lane < nx, RowI{}};
    row_on[r] = r < ny && nx > 0;
    rows_on += row_on[r];
  }
  uint32_t processed = 0;
  uint64_t evals = 0;
  // The list in batches: each row's entries of a batch (in list, i.e. depth, order), then
  // each row over them; a row's state is kept in memory only between batches. Batches
  // stop at the tile's termination, so entries behind it are never looked at.
  alignas(64) uint32_t batch_rows[kT][kBatch];
  for (uint32_t b = 0; b < count && rows_on > 0; b += kBatch) {
    const uint32_t e = std::min(count, b + kBatch);
    uint32_t n[kT] = {};
    for (uint32_t j = b; j < e; ++j) {
      int r0, r1;
      RowRange(splats[list[j]], y0, ny, r0, r1);
      for (int r = r0; r <= r1; ++r) {
        batch_rows[r][n[r]] = j;
        n[r] += row_on[r];  // branch-free: a finished row keeps overwriting one slot
      }
    }
    for (int r = 0; r < ny; ++r) {
      if (n[r] == 0) continue;
      const float pyc = y0 + r + 0.5f;
      const uint32_t* entries = batch_rows[r];
      RowState st = state[r];
      uint32_t q = 0;
      while (q < n[r]) {
        const uint32_t chunk_end = std::min(n[r], q + kCheckEvery);
        for (; q < chunk_end; ++q) {
          const uint32_t j = entries[q];  // its splat is in cache: the list pass just read it
          BlendRow<kDepth>(splats[list[j]], pyc, xc, static_cast<int32_t>(j + 1), k, st);
        }
        if (!AnyLane(st.active)) {
          row_on[r] = false;
          --rows_on;
          break;
        }
      }
      state[r] = st;
      evals += q;
      processed = std::max(processed, entries[q - 1] + 1);
    }
  }
  const float* bg = ctx.options.background;
  for (int r = 0; r < ny; ++r) {
    const RowState& st = state[r];
    for (int x = 0; x < nx; ++x) {
      const size_t pix = size_t(y0 + r) * cam.width + (x0 + x);
      const float Tf = st.T[x];
      ctx.rgb[3 * pix] = st.Cr[x] + Tf * bg[0];
      ctx.rgb[3 * pix + 1] = st.Cg[x] + Tf * bg[1];
      ctx.rgb[3 * pix + 2] = st.Cb[x] + Tf * bg[2];
      const float A = 1.0f - Tf;
      ctx.alpha[pix] = A;
      // sum w_i = 1 - T_final, accumulated directly: accurate also where it is tiny.
      ctx.weight_sum[pix] = kDepth ? st.Ws[x] : A;
      ctx.depth[pix] = kDepth ? st.Dz[x] / std::max(st.Ws[x], kDepthEps) : 0.0f;
      ctx.final_T[pix] = Tf;
      ctx.last_contrib[pix] = static_cast<uint32_t>(st.last[x]);
    }
  }
  ctx.tile_processed[tile] = processed;
  ctx.tile_row_evals[tile] = evals;
}

// Per-pixel state of the backward pass, one row vector per tile row.
struct BackPixels {
  RowF T[kT];
  RowF gr[kT], gg[kT], gb[kT], gd[kT], gfin[kT];
  RowF ar[kT], ag[kT], ab[kT], ad[kT];
  RowI last[kT];
};

// One Gaussian's gradient lanes over the rows of a tile. As local row vectors they stay in
// registers across the rows; the 16-lane loops this replaced kept them in memory, and GCC
// guarded their masked stores with a data-dependent branch (blend backward 1.13-1.15x faster,
// bit-identical: README "The backward blend keeps its row state in registers").
struct RowGrads {
  RowF v[kPairGrads];
};

inline RowF AbsRow(RowF x) { return std::bit_cast<RowF>(std::bit_cast<RowU>(x) & 0x7fffffffu); }

// One Gaussian over one tile row of the backward (selects only, no branch): its gradient
// lanes, and the row's transmittance and behind-colour accumulators peeled back by it.
template <bool kDepth>
__attribute__((always_inline)) inline void BackRow(const Splat& s, float pyc, RowF xc, BackPixels& px, int r, int32_t j,
                                                   const BlendConsts& k, RowGrads& G) {
  const float a = s.ca, b = s.cb, c = s.cc;
  const float cr = s.r, cg = s.g, cb = s.b, z = s.z;
  const RowF T = px.T[r], ar = px.ar[r], ag = px.ag[r], ab = px.ab[r];
  const RowF gr = px.gr[r], gg = px.gg[r], gb = px.gb[r], gfin = px.gfin[r];
  const RowFootprint f = EvalRow(s, pyc, xc, k);
  const float dy = f.dy;
  const RowF dx = f.dx, e = f.e, raw = f.raw, alpha = f.alpha;
  const RowI ok = (j < px.last[r]) & f.inside;
  const RowF oma = 1.0f - alpha;
  const RowF roma = 1.0f / oma;
  const RowF Ti = T * roma;
  const RowF w = alpha * Ti;
  // The products are spelled in the order that makes GCC contract the same ones into FMAs
  // as in the 16-lane loops this replaced, so the results stayed bit-identical.
  const RowF dg = (cg - ag) * gg;
  RowF dLdc = (cr - ar) * gr + dg + (cb - ab) * gb;
  if constexpr (kDepth) dLdc += (z - px.ad[r]) * px.gd[r];
  const RowF gf = gfin * roma;
  const RowF dLda = Ti * dLdc + gf;
  const RowI unclamped = ok & (raw < k.max_alpha);
  const RowF gpow = unclamped ? dLda * alpha : RowF{};
  const RowF gop = unclamped ? dLda * e : RowF{};
  const RowF gmx = -gpow * (a * dx + b * dy);
  const RowF gmy = -gpow * (b * dx + c * dy);
  G.v[0] += gmx;
  G.v[1] += gmy;
  G.v[2] += -0.5f * gpow * dx * dx;
  G.v[3] += -gpow * dx * dy;
  G.v[4] += -0.5f * gpow * dy * dy;
  G.v[5] += gop;
  const RowF wv = ok ? w : RowF{};
  G.v[6] += wv * gr;
  G.v[7] += wv * gg;
  G.v[8] += wv * gb;
  if constexpr (kDepth) G.v[9] += wv * px.gd[r];
  G.v[10] += AbsRow(gmx);
  G.v[11] += AbsRow(gmy);
  px.ar[r] = ok ? alpha * cr + oma * ar : ar;
  px.ag[r] = ok ? alpha * cg + oma * ag : ag;
  px.ab[r] = ok ? alpha * cb + oma * ab : ab;
  if constexpr (kDepth) px.ad[r] = ok ? alpha * z + oma * px.ad[r] : px.ad[r];
  px.T[r] = ok ? Ti : T;
}

// Fixed-order pairwise sum of a row's 16 lanes: (lane x + lane x+8), then + x+4, then
// (h0 + h2) + (h1 + h3) (deterministic, independent of the vector width).
inline float SumRow(RowF v) {
  static_assert(kT == 16);
  typedef float Half __attribute__((vector_size(8 * sizeof(float))));
  typedef float Quarter __attribute__((vector_size(4 * sizeof(float))));
  const Half h = __builtin_shufflevector(v, v, 0, 1, 2, 3, 4, 5, 6, 7) +
                 __builtin_shufflevector(v, v, 8, 9, 10, 11, 12, 13, 14, 15);
  const Quarter q = __builtin_shufflevector(h, h, 0, 1, 2, 3) + __builtin_shufflevector(h, h, 4, 5, 6, 7);
  return (q[0] + q[2]) + (q[1] + q[3]);
}

template <bool kDepth>
void BackwardTile(RasterContext& ctx, int tile, const BlendConsts& k, const OutputGrads& og) {
  const Camera& cam = ctx.camera;
  const int tx = tile % ctx.tiles_x, ty = tile / ctx.tiles_x;
  const int x0 = tx * kT, y0 = ty * kT;
  const int nx = std::min(kT, cam.width - x0), ny = std::min(kT, cam.height - y0);
  const uint32_t begin = ctx.tile_start[tile], count = ctx.tile_start[tile + 1] - begin;
  float* pair_grads = ctx.pair_grads.data() + size_t(begin) * kPairGrads;
  if (count == 0) return;
  BackPixels px;
  RowF xc;
  for (int x = 0; x < kT; ++x) xc[x] = x0 + x + 0.5f;
  int32_t row_last[kT];
  const float* bg = ctx.options.background;
  int32_t max_last = 0;
  for (int y = 0; y < kT; ++y) {
    row_last[y] = 0;
    px.ar[y] = px.ag[y] = px.ab[y] = px.ad[y] = RowF{};
    for (int x = 0; x < kT; ++x) {
      if (x < nx && y < ny) {
        const size_t pix = size_t(y0 + y) * cam.width + (x0 + x);
        const float Tf = ctx.final_T[pix];
        const float W = ctx.weight_sum[pix];
        float gr = 0, gg = 0, gb = 0, galpha = 0, gdep = 0;
        if (og.rgb) gr = og.rgb[3 * pix], gg = og.rgb[3 * pix + 1], gb = og.rgb[3 * pix + 2];
        if (og.alpha) galpha = og.alpha[pix];
        if (og.depth) {
          // depth = D / max(W, eps), W = sum w_i = 1 - T_final:
          // dL/dD = g / max(W, eps), dL/dW = -g * depth / W where W > eps.
          gdep = og.depth[pix] / std::max(W, kDepthEps);
          if (W > kDepthEps) galpha -= og.depth[pix] * ctx.depth[pix] / W;
        }
        px.T[y][x] = Tf;
        px.gr[y][x] = gr, px.gg[y][x] = gg, px.gb[y][x] = gb, px.gd[y][x] = gdep;
        // Background and accumulated alpha both depend on alpha_i only through T_final.
        px.gfin[y][x] = Tf * (galpha - (bg[0] * gr + bg[1] * gg + bg[2] * gb));
        px.last[y][x] = static_cast<int32_t>(ctx.last_contrib[pix]);
      } else {
        px.T[y][x] = 1.0f;
        px.gr[y][x] = px.gg[y][x] = px.gb[y][x] = px.gd[y][x] = px.gfin[y][x] = 0.0f;
        px.last[y][x] = 0;
      }
      row_last[y] = std::max(row_last[y], px.last[y][x]);
    }
    max_last = std::max(max_last, row_last[y]);
  }
  // Entries behind every pixel's last contributor get no gradient.
  std::memset(pair_grads + size_t(max_last) * kPairGrads, 0, sizeof(float) * kPairGrads * (count - max_last));
  const uint32_t* list = ctx.tile_list.data() + begin;
  const Splat* splats = ctx.splats.data();
  for (int32_t j = max_last - 1; j >= 0; --j) {
    if (j >= int32_t(kPrefetch)) __builtin_prefetch(&splats[list[j - kPrefetch]]);
    const Splat& s = splats[list[j]];
    int r0, r1;
    RowRange(s, y0, ny, r0, r1);
    RowGrads G = {};
    for (int r = r0; r <= r1; ++r) {
      if (j >= row_last[r]) continue;
      BackRow<kDepth>(s, y0 + r + 0.5f, xc, px, r, j, k, G);
    }
    float* out = pair_grads + size_t(j) * kPairGrads;
    for (int q = 0; q < kPairGrads; ++q) out[q] = SumRow(G.v[q]);
  }
}

BlendConsts MakeConsts(const RenderOptions& o) {
  return {-0.5f * o.sigma_cutoff * o.sigma_cutoff, o.min_alpha, o.max_alpha, o.min_transmittance};
}

}  // namespace

void BlendTiles(RasterContext& ctx) {
  const size_t num_pixels = size_t(ctx.camera.width) * ctx.camera.height;
  const int num_tiles = ctx.tiles_x * ctx.tiles_y;
  ctx.rgb.resize(3 * num_pixels);
  ctx.alpha.resize(num_pixels);
  ctx.depth.resize(num_pixels);
  ctx.final_T.resize(num_pixels);
  ctx.weight_sum.resize(num_pixels);
  ctx.last_contrib.resize(num_pixels);
  ctx.tile_processed.resize(num_tiles);
  ctx.tile_row_evals.resize(num_tiles);
  const BlendConsts k = MakeConsts(ctx.options);
  const bool depth = ctx.options.depth;
  tbb::parallel_for(tbb::blocked_range<int>(0, num_tiles, 1), [&](const auto& range) {
    for (int t = range.begin(); t != range.end(); ++t) {
      depth ? BlendTile<true>(ctx, t, k) : BlendTile<false>(ctx, t, k);
    }
  });
  uint64_t tile_evals = 0, row_evals = 0;
  for (int t = 0; t < num_tiles; ++t) {
    tile_evals += uint64_t(ctx.tile_processed[t]) * kT * kT;
    row_evals += ctx.tile_row_evals[t] * kT;
  }
  ctx.tile_evals = tile_evals;
  ctx.row_evals = row_evals;
}

void BackwardTiles(RasterContext& ctx, const OutputGrads& og) {
  const int num_tiles = ctx.tiles_x * ctx.tiles_y;
  if (ctx.pair_grads.size() < ctx.num_pairs * kPairGrads) {
    ctx.pair_grads.resize(ctx.num_pairs * kPairGrads);
  }
  const BlendConsts k = MakeConsts(ctx.options);
  const bool depth = ctx.options.depth;
  tbb::parallel_for(tbb::blocked_range<int>(0, num_tiles, 1), [&](const auto& range) {
    for (int t = range.begin(); t != range.end(); ++t) {
      depth ? BackwardTile<true>(ctx, t, k, og) : BackwardTile<false>(ctx, t, k, og);
    }
  });
}

}  // namespace smokegs::splat::internal
