// The projection backward of 16 Gaussians side by side: per Gaussian the arithmetic of
// rasterizer.cc's scalar ProjectOne, then its backward, with one lane of a 16-float vector
// per Gaussian (GCC's vector extensions). The scalar backward this replaced spent about
// 1,500 cycles per visible Gaussian on 3x3 products, the same at every training
// resolution (README "The projection backward runs 16 Gaussians side by side").
//
// The lane vectors are passed and returned only between this file's functions, so GCC's
// note that their ABI depends on the target (without -march=native) does not apply; it is
// silenced in CMakeLists.txt (the note comes at code generation, where a pragma no longer
// reaches).

#include <algorithm>
#include <cmath>

#include "src/splat/internal.h"

namespace smokegs::splat::internal {

namespace {

constexpr int kL = kProjectLanes;
typedef float LF __attribute__((vector_size(kL * sizeof(float))));
typedef int32_t LI __attribute__((vector_size(kL * sizeof(int32_t))));

// 3x3 and 2x2 matrices of lanes, row-major.
struct L33 {
  LF m[3][3];
};
struct L22 {
  LF m[2][2];
};

L33 Mul(const L33& a, const L33& b) {
  L33 c;
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) c.m[r][k] = a.m[r][0] * b.m[0][k] + a.m[r][1] * b.m[1][k] + a.m[r][2] * b.m[2][k];
  }
  return c;
}
// a * b^T
L33 MulT(const L33& a, const L33& b) {
  L33 c;
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) c.m[r][k] = a.m[r][0] * b.m[k][0] + a.m[r][1] * b.m[k][1] + a.m[r][2] * b.m[k][2];
  }
  return c;
}
// a^T * b
L33 TMul(const L33& a, const L33& b) {
  L33 c;
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) c.m[r][k] = a.m[0][r] * b.m[0][k] + a.m[1][r] * b.m[1][k] + a.m[2][r] * b.m[2][k];
  }
  return c;
}
L22 Mul(const L22& a, const L22& b) {
  L22 c;
  for (int r = 0; r < 2; ++r) {
    for (int k = 0; k < 2; ++k) c.m[r][k] = a.m[r][0] * b.m[0][k] + a.m[r][1] * b.m[1][k];
  }
  return c;
}
L33 Broadcast(const Eigen::Matrix3f& w) {
  L33 c;
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) c.m[r][k] = LF{} + w(r, k);
  }
  return c;
}

// Per-lane calls of a scalar function (exp and sqrt: a few per Gaussian).
template <typename Fn>
LF PerLane(LF x, Fn fn) {
  for (int l = 0; l < kL; ++l) x[l] = fn(x[l]);
  return x;
}

}  // namespace

void ProjectBackwardLanes(const GaussianParams& gp, const uint32_t* ids, int n, const Camera& cam, const CamData& cd,
                          const RenderOptions& opt, const float (*g)[kProjectLanes], GaussianGrads& out,
                          PoseAcc* pose) {
  const size_t sh_floats = size_t(gp.sh_stride) * 3;
  const int deg = opt.sh_degree;
  const int K = (deg + 1) * (deg + 1);
  // Lanes past n repeat the last Gaussian (finite values); their results are not written.
  size_t id[kL];
  for (int l = 0; l < kL; ++l) id[l] = ids[std::min(l, n - 1)];
  LF p[3], q[4], log_s[3], logit, gv[kPairGrads];
  for (int l = 0; l < kL; ++l) {
    const size_t i = id[l];
    for (int c = 0; c < 3; ++c) p[c][l] = gp.means[3 * i + c], log_s[c][l] = gp.log_scales[3 * i + c];
    for (int c = 0; c < 4; ++c) q[c][l] = gp.quats[4 * i + c];
    logit[l] = gp.opacity_logits[i];
  }
  for (int k = 0; k < kPairGrads; ++k) {
    for (int l = 0; l < kL; ++l) gv[k][l] = g[k][l];
  }
  const L33 W = Broadcast(cd.W);

  // ---- the projection (ProjectOne) ----
  LF pc[3];
  for (int r = 0; r < 3; ++r) pc[r] = W.m[r][0] * p[0] + W.m[r][1] * p[1] + W.m[r][2] * p[2] + cd.t(r);
  const LF x = pc[0], y = pc[1], z = pc[2];
  const LF rz = 1.0f / z, rz2 = rz * rz;
  const LF ux = x * rz, vy = y * rz;
  LF u = ux < -cd.lim_x_neg ? LF{} - cd.lim_x_neg : ux;
  u = cd.lim_x_pos < u ? LF{} + cd.lim_x_pos : u;
  LF v = vy < -cd.lim_y_neg ? LF{} - cd.lim_y_neg : vy;
  v = cd.lim_y_pos < v ? LF{} + cd.lim_y_pos : v;
  const LI u_free = u == ux, v_free = v == vy;
  LF s[3];
  for (int c = 0; c < 3; ++c) s[c] = PerLane(log_s[c], [](float a) { return std::exp(a); });
  const LF qn2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
  const LF qnorm = PerLane(qn2, [](float a) { return std::sqrt(a); });
  LF qn[4];
  for (int k = 0; k < 4; ++k) qn[k] = q[k] / qnorm;
  const LF w = qn[0], qx = qn[1], qy = qn[2], qz = qn[3];
  L33 Rq;
  Rq.m[0][0] = 1.0f - 2.0f * (qy * qy + qz * qz), Rq.m[0][1] = 2.0f * (qx * qy - w * qz);
  Rq.m[0][2] = 2.0f * (qx * qz + w * qy), Rq.m[1][0] = 2.0f * (qx * qy + w * qz);
  Rq.m[1][1] = 1.0f - 2.0f * (qx * qx + qz * qz), Rq.m[1][2] = 2.0f * (qy * qz - w * qx);
  Rq.m[2][0] = 2.0f * (qx * qz - w * qy), Rq.m[2][1] = 2.0f * (qy * qz + w * qx);
  Rq.m[2][2] = 1.0f - 2.0f * (qx * qx + qy * qy);
  L33 M;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) M.m[r][c] = Rq.m[r][c] * s[c];
  }
  const L33 Sigma = MulT(M, M);
  const L33 SigmaC = MulT(Mul(W, Sigma), W);
  // J = [[fx/z, 0, -fx u/z], [0, fy/z, -fy v/z]].
  const LF J00 = cam.fx * rz, J02 = -cam.fx * u * rz, J11 = cam.fy * rz, J12 = -cam.fy * v * rz;
  // S2 = J SigmaC J^T, with J's zeros skipped.
  const LF T00 = J00 * SigmaC.m[0][0] + J02 * SigmaC.m[2][0], T01 = J00 * SigmaC.m[0][1] + J02 * SigmaC.m[2][1];
  const LF T02 = J00 * SigmaC.m[0][2] + J02 * SigmaC.m[2][2], T10 = J11 * SigmaC.m[1][0] + J12 * SigmaC.m[2][0];
  const LF T11 = J11 * SigmaC.m[1][1] + J12 * SigmaC.m[2][1], T12 = J11 * SigmaC.m[1][2] + J12 * SigmaC.m[2][2];
  L22 S2;
  S2.m[0][0] = T00 * J00 + T02 * J02;
  S2.m[1][1] = T11 * J11 + T12 * J12;
  S2.m[0][1] = S2.m[1][0] = 0.5f * ((T01 * J11 + T02 * J12) + (T10 * J00 + T12 * J02));
  const LF d00 = S2.m[0][0] + opt.low_pass, d11 = S2.m[1][1] + opt.low_pass, d01 = S2.m[0][1];
  const LF det0 = S2.m[0][0] * S2.m[1][1] - S2.m[0][1] * S2.m[0][1];
  const LF det1 = d00 * d11 - d01 * d01;
  const LF comp = opt.mip_filter ? PerLane(det0 / det1, [](float a) { return std::sqrt(a); }) : LF{} + 1.0f;
  const LF rdet = 1.0f / det1;
  L22 conic;
  conic.m[0][0] = d11 * rdet, conic.m[0][1] = conic.m[1][0] = -d01 * rdet, conic.m[1][1] = d00 * rdet;
  const LF sig = 1.0f / (1.0f + PerLane(-logit, [](float a) { return std::exp(a); }));
  LF dir[3];
  for (int c = 0; c < 3; ++c) dir[c] = p[c] - cd.C(c);
  const LF dir_len = PerLane(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2], [](float a) { return std::sqrt(a); });
  const LI has_dir = dir_len > 0.0f;
  LF dirn[3];
  for (int c = 0; c < 3; ++c) dirn[c] = has_dir ? dir[c] / dir_len : LF{} + (c == 2 ? 1.0f : 0.0f);
  LF Y[16], dY[16][3];
  ShBasisOf<LF>(deg, dirn[0], dirn[1], dirn[2], Y, deg > 0 ? dY : nullptr);
  LF sh[16][3];
  for (int k = 0; k < K; ++k) {
    for (int c = 0; c < 3; ++c) {
      for (int l = 0; l < kL; ++l) sh[k][c][l] = gp.sh[id[l] * sh_floats + 3 * k + c];
    }
  }
  LF g_raw[3];
  for (int c = 0; c < 3; ++c) {
    LF acc = LF{} + 0.5f;
    for (int k = 0; k < K; ++k) acc += Y[k] * sh[k][c];
    g_raw[c] = acc > 0.0f ? gv[6 + c] : LF{};
  }

  // ---- its backward (ProjectBackwardOne) ----
  LF g_pc[3] = {};
  // conic = inv(S2d): dL/dS2d = -conic G conic, G symmetric.
  L22 Gc;
  Gc.m[0][0] = gv[2], Gc.m[0][1] = Gc.m[1][0] = 0.5f * gv[3], Gc.m[1][1] = gv[4];
  L22 neg_conic;
  for (int r = 0; r < 2; ++r) {
    for (int c = 0; c < 2; ++c) neg_conic.m[r][c] = -conic.m[r][c];
  }
  L22 G_S2 = Mul(Mul(neg_conic, Gc), conic);
  const LF g_op = gv[5];
  const LF g_logit = g_op * comp * sig * (1.0f - sig);
  if (opt.mip_filter) {
    const LF g_comp = g_op * sig;
    const LF rd0 = 1.0f / det0;
    L22 S2inv;
    S2inv.m[0][0] = S2.m[1][1] * rd0, S2inv.m[0][1] = S2inv.m[1][0] = -S2.m[0][1] * rd0;
    S2inv.m[1][1] = S2.m[0][0] * rd0;
    const LF f = g_comp * 0.5f * comp;
    for (int r = 0; r < 2; ++r) {
      for (int c = 0; c < 2; ++c) G_S2.m[r][c] += f * (S2inv.m[r][c] - conic.m[r][c]);
    }
  }
  // S2 = J SigmaC J^T: G_Sc = J^T G_S2 J, G_J = 2 G_S2 J SigmaC.
  const LF Jm[2][3] = {{J00, LF{}, J02}, {LF{}, J11, J12}};
  L33 G_Sc;
  for (int r = 0; r < 3; ++r) {
    const LF a0 = Jm[0][r] * G_S2.m[0][0] + Jm[1][r] * G_S2.m[1][0];
    const LF a1 = Jm[0][r] * G_S2.m[0][1] + Jm[1][r] * G_S2.m[1][1];
    for (int c = 0; c < 3; ++c) G_Sc.m[r][c] = a0 * Jm[0][c] + a1 * Jm[1][c];
  }
  LF G_J[2][3];
  for (int r = 0; r < 2; ++r) {
    LF b[3];
    for (int k = 0; k < 3; ++k) b[k] = 2.0f * (G_S2.m[r][0] * Jm[0][k] + G_S2.m[r][1] * Jm[1][k]);
    for (int c = 0; c < 3; ++c) G_J[r][c] = b[0] * SigmaC.m[0][c] + b[1] * SigmaC.m[1][c] + b[2] * SigmaC.m[2][c];
  }
  // SigmaC = W Sigma W^T.
  const L33 G_Sigma = Mul(TMul(W, G_Sc), W);
  L33 G_W = {};
  if (pose) {
    const L33 a = Mul(Mul(G_Sc, W), Sigma);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) G_W.m[r][c] = 2.0f * a.m[r][c];
    }
  }
  // Sigma = M M^T, M = Rq diag(s).
  const L33 GS_M = Mul(G_Sigma, M);
  L33 G_R;
  LF g_log_s[3];
  for (int c = 0; c < 3; ++c) {
    for (int r = 0; r < 3; ++r) G_R.m[r][c] = 2.0f * GS_M.m[r][c] * s[c];
    g_log_s[c] =
        (2.0f * GS_M.m[0][c] * Rq.m[0][c] + 2.0f * GS_M.m[1][c] * Rq.m[1][c] + 2.0f * GS_M.m[2][c] * Rq.m[2][c]) * s[c];
  }
  LF g_q[4];
  {
    const auto& G = G_R.m;
    LF gq[4];
    gq[0] = 2.0f * (-qz * G[0][1] + qy * G[0][2] + qz * G[1][0] - qx * G[1][2] - qy * G[2][0] + qx * G[2][1]);
    gq[1] = 2.0f * (qy * G[0][1] + qz * G[0][2] + qy * G[1][0] - 2.0f * qx * G[1][1] - w * G[1][2] + qz * G[2][0] +
                    w * G[2][1] - 2.0f * qx * G[2][2]);
    gq[2] = 2.0f * (-2.0f * qy * G[0][0] + qx * G[0][1] + w * G[0][2] + qx * G[1][0] + qz * G[1][2] - w * G[2][0] +
                    qz * G[2][1] - 2.0f * qy * G[2][2]);
    gq[3] = 2.0f * (-2.0f * qz * G[0][0] - w * G[0][1] + qx * G[0][2] + w * G[1][0] - 2.0f * qz * G[1][1] +
                    qy * G[1][2] + qx * G[2][0] + qy * G[2][1]);
    const LF dot = gq[0] * qn[0] + gq[1] * qn[1] + gq[2] * qn[2] + gq[3] * qn[3];
    for (int k = 0; k < 4; ++k) g_q[k] = (gq[k] - qn[k] * dot) / qnorm;
  }
  // J(x, y, z): J00 = fx/z, J02 = -fx u/z, J11 = fy/z, J12 = -fy v/z.
  g_pc[2] += -cam.fx * rz2 * G_J[0][0] - cam.fy * rz2 * G_J[1][1];
  g_pc[2] += cam.fx * u * rz2 * G_J[0][2] + cam.fy * v * rz2 * G_J[1][2];
  const LF g_u = -cam.fx * rz * G_J[0][2], g_v = -cam.fy * rz * G_J[1][2];
  g_pc[0] += u_free ? g_u * rz : LF{};
  g_pc[2] += u_free ? -g_u * x * rz2 : LF{};
  g_pc[1] += v_free ? g_v * rz : LF{};
  g_pc[2] += v_free ? -g_v * y * rz2 : LF{};
  // Mean: mx = fx x/z + cx, my = fy y/z + cy.
  g_pc[0] += gv[0] * cam.fx * rz;
  g_pc[1] += gv[1] * cam.fy * rz;
  g_pc[2] += -(gv[0] * cam.fx * x + gv[1] * cam.fy * y) * rz2;
  g_pc[2] += gv[9];
  // pc = W p + t.
  LF g_p[3], g_t[3];
  for (int c = 0; c < 3; ++c) g_p[c] = W.m[0][c] * g_pc[0] + W.m[1][c] * g_pc[1] + W.m[2][c] * g_pc[2];
  for (int r = 0; r < 3; ++r) {
    g_t[r] = g_pc[r];
    for (int c = 0; c < 3; ++c) G_W.m[r][c] += g_pc[r] * p[c];
  }
  // Colour from SH: the basis' gradient through the view direction.
  if (deg > 0) {
    LF g_dn[3] = {};
    for (int k = 1; k < K; ++k) {
      const LF gk = g_raw[0] * sh[k][0] + g_raw[1] * sh[k][1] + g_raw[2] * sh[k][2];
      for (int c = 0; c < 3; ++c) g_dn[c] += gk * dY[k][c];
    }
    const LF along = dirn[0] * g_dn[0] + dirn[1] * g_dn[1] + dirn[2] * g_dn[2];
    LF g_dir[3];
    for (int c = 0; c < 3; ++c) g_dir[c] = has_dir ? (g_dn[c] - dirn[c] * along) / dir_len : LF{};
    // dir = p - C, C = -W^T t.
    for (int c = 0; c < 3; ++c) g_p[c] += g_dir[c];
    for (int r = 0; r < 3; ++r) {
      g_t[r] += W.m[r][0] * g_dir[0] + W.m[r][1] * g_dir[1] + W.m[r][2] * g_dir[2];
      for (int c = 0; c < 3; ++c) G_W.m[r][c] += cd.t(r) * g_dir[c];
    }
  }

  for (int l = 0; l < n; ++l) {
    const size_t i = id[l];
    for (int c = 0; c < 3; ++c) {
      out.means[3 * i + c] = g_p[c][l];
      out.log_scales[3 * i + c] = g_log_s[c][l];
    }
    for (int c = 0; c < 4; ++c) out.quats[4 * i + c] = g_q[c][l];
    out.opacity_logits[i] = g_logit[l];
    float* gsh = out.sh.data() + i * sh_floats;
    for (int k = 0; k < K; ++k) {
      for (int c = 0; c < 3; ++c) gsh[3 * k + c] = g_raw[c][l] * Y[k][l];
    }
  }
  if (pose) {
    for (int l = 0; l < n; ++l) {
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) pose->GW[3 * r + c] += G_W.m[r][c][l];
        pose->gt[r] += g_t[r][l];
      }
    }
  }
}

}  // namespace smokegs::splat::internal
