#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "smokegs/io/colmap_model.h"
#include "smokegs/io/error.h"
#include "smokegs/priors/depth_metrics.h"
#include "smokegs/priors/depth_prior.h"
#include "smokegs/priors/mesh.h"
#include "smokegs/priors/sparse_depth.h"
#include "test_util.h"

namespace smokegs::priors {
namespace {

// A 40x30 camera at the origin looking down +z (identity pose).
View FrontCamera(int w = 40, int h = 30, double f = 35) {
  View v;
  v.name = "front.png";
  v.camera = {w, h, f, f * 1.1, w / 2.0 + 0.3, h / 2.0 - 0.2};
  return v;
}

// Ray through pixel centre (x, y) in camera space, z = 1.
Eigen::Vector3d PixelRay(const View& v, int x, int y) {
  return {(x + 0.5 - v.camera.cx) / v.camera.fx, (y + 0.5 - v.camera.cy) / v.camera.fy, 1.0};
}

TEST(DepthCaster, SphereMatchesAnalyticDepth) {
  // Sphere of radius r at c; an rotated, translated camera; z of the first root.
  const Eigen::Vector3f c(0.3f, -0.2f, 5.f);
  const float radius = 1.5f;
  View v = FrontCamera();
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.1, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  v.R = R;
  v.t = Eigen::Vector3d(0.2, -0.1, 0.4);
  DepthCaster caster = DepthCaster::FromEllipsoids(GaussiansToEllipsoids(
      [&] {
        splat::GaussianModel m;
        m.max_sh_degree = m.active_sh_degree = 0;
        m.Resize(1);
        for (int k = 0; k < 3; ++k) m.means[k] = c[k], m.log_scales[k] = std::log(radius);
        m.quats = {1, 0, 0, 0};
        m.opacity_logits[0] = 5.f;
        std::fill(m.sh.begin(), m.sh.end(), 0.f);
        return m;
      }(),
      {0.5f, 1.0f}));
  const FloatImage depth = caster.CastDepth(v, {7});      // odd band size: exercises the last band
  const Eigen::Vector3d cc = R * c.cast<double>() + v.t;  // centre in camera space
  int hits = 0, misses = 0;
  double max_err = 0;
  for (int y = 0; y < depth.height; ++y) {
    for (int x = 0; x < depth.width; ++x) {
      const Eigen::Vector3d d = PixelRay(v, x, y);
      // |t d - cc|^2 = r^2
      const double a = d.squaredNorm(), b = -2 * d.dot(cc), q = cc.squaredNorm() - radius * radius;
      const double disc = b * b - 4 * a * q;
      if (disc < 1e-3) {  // tangent rays are ambiguous in float
        if (disc < -1e-3) {
          EXPECT_EQ(depth.at(x, y), 0.f) << x << "," << y;
          ++misses;
        }
        continue;
      }
      const double z = (-b - std::sqrt(disc)) / (2 * a);
      max_err = std::max(max_err, std::abs(depth.at(x, y) - z));
      ++hits;
    }
  }
  EXPECT_GT(hits, 100);
  EXPECT_GT(misses, 100);
  EXPECT_LT(max_err, 1e-4) << "max |z - analytic| over " << hits << " hits";
  std::printf("sphere: max |z - analytic| = %.2e over %d hits\n", max_err, hits);
}

TEST(DepthCaster, RotatedEllipsoidFromGaussian) {
  // One Gaussian with a rotation and anisotropic scales at k = 2 sigma. Check the ray-cast
  // depth against the analytic ellipsoid (quaternion order w,x,y,z; k applied).
  const Eigen::Quaternionf q = Eigen::Quaternionf(Eigen::AngleAxisf(0.7f, Eigen::Vector3f(1, 2, 0.5f).normalized()));
  const Eigen::Vector3f sigma(0.6f, 0.3f, 0.9f), mu(0.1f, 0.2f, 4.f);
  const float k = 2.f;
  splat::GaussianModel m;
  m.max_sh_degree = m.active_sh_degree = 0;
  m.Resize(2);
  std::fill(m.sh.begin(), m.sh.end(), 0.f);
  for (int i = 0; i < 3; ++i) m.means[i] = mu[i], m.log_scales[i] = std::log(sigma[i]);
  // Unnormalised quaternion: the conversion must normalise.
  m.quats = {2 * q.w(), 2 * q.x(), 2 * q.y(), 2 * q.z(), 1, 0, 0, 0};
  m.opacity_logits = {splat::InverseSigmoid(0.8f), splat::InverseSigmoid(0.2f)};
  for (int i = 3; i < 6; ++i) m.means[i] = 0.f, m.log_scales[i] = 0.f;
  const Ellipsoids e = GaussiansToEllipsoids(m, {0.5f, k});
  ASSERT_EQ(e.size(), 1u);  // the second (opacity 0.2) is dropped
  EXPECT_EQ(e.source[0], 0u);
  EXPECT_NEAR(e.rotations[0].angularDistance(q), 0.f, 1e-5f);
  EXPECT_NEAR((e.scales[0] - k * sigma).norm(), 0.f, 1e-6f);
  EXPECT_EQ(GaussiansToEllipsoids(m, {0.1f, k}).size(), 2u);

  const View v = FrontCamera();
  const FloatImage depth = DepthCaster::FromEllipsoids(e).CastDepth(v);
  const Eigen::Matrix3d Rm = q.toRotationMatrix().cast<double>();
  const Eigen::Vector3d S = (k * sigma).cast<double>();
  int hits = 0;
  double max_err = 0;
  for (int y = 0; y < depth.height; ++y) {
    for (int x = 0; x < depth.width; ++x) {
      // Local frame: y(t) = S^-1 R^T (t d - mu); |y|^2 = 1.
      const Eigen::Vector3d d = (S.cwiseInverse().asDiagonal() * Rm.transpose() * PixelRay(v, x, y));
      const Eigen::Vector3d o = S.cwiseInverse().asDiagonal() * Rm.transpose() * (-mu.cast<double>());
      const double a = d.squaredNorm(), b = 2 * d.dot(o), c = o.squaredNorm() - 1;
      const double disc = b * b - 4 * a * c;
      if (std::abs(disc) < 1e-2) continue;
      if (disc < 0) {
        EXPECT_EQ(depth.at(x, y), 0.f);
        continue;
      }
      max_err = std::max(max_err, std::abs(depth.at(x, y) - (-b - std::sqrt(disc)) / (2 * a)));
      ++hits;
    }
  }
  EXPECT_GT(hits, 100);
  EXPECT_LT(max_err, 1e-4);
  std::printf("ellipsoid: max |z - analytic| = %.2e over %d hits\n", max_err, hits);
}

void WriteText(const std::filesystem::path& p, const std::string& s) { std::ofstream(p) << s; }

TEST(DepthCaster, PlaneMeshFromPlyAndObj) {
  // A tilted plane z = 3 + 0.2 x through a quad (two triangles); z per pixel centre is
  // z = 3 / (1 - 0.2 dx) for the camera ray (dx, dy, 1).
  test::TempDir dir;
  WriteText(dir / "plane.obj", "# quad\nv -20 -20 -1\nv 20 -20 7\nv 20 20 7\nv -20 20 -1\nf 1/1 2/2 3/3 -1/4\n");
  WriteText(dir / "plane.ply",
            "ply\nformat ascii 1.0\ncomment x\nelement vertex 4\nproperty float x\n"
            "property float y\nproperty float z\nproperty uchar red\nelement face 2\n"
            "property list uchar int vertex_indices\nend_header\n"
            "-20 -20 -1 9\n20 -20 7 9\n20 20 7 9\n-20 20 -1 9\n3 0 1 2\n3 0 2 3\n");
  // Binary little endian, double coordinates, uint indices.
  {
    std::ofstream out(dir / "plane_bin.ply", std::ios::binary);
    out << "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty double x\nproperty double y\n"
           "property double z\nelement face 1\nproperty list uchar uint vertex_indices\nend_header\n";
    const double xyz[12] = {-20, -20, -1, 20, -20, 7, 20, 20, 7, -20, 20, -1};
    out.write(reinterpret_cast<const char*>(xyz), sizeof(xyz));
    const uint8_t n = 4;
    const uint32_t idx[4] = {0, 1, 2, 3};
    out.write(reinterpret_cast<const char*>(&n), 1);
    out.write(reinterpret_cast<const char*>(idx), sizeof(idx));
  }
  // Binary big endian, float coordinates, int count and short indices, an extra property.
  {
    std::ofstream out(dir / "plane_be.ply", std::ios::binary);
    out << "ply\nformat binary_big_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
           "property float z\nproperty uchar alpha\nelement face 2\nproperty list int short "
           "vertex_indices\nend_header\n";
    auto put = [&](const void* p, size_t n) {
      const char* b = static_cast<const char*>(p);
      for (size_t i = 0; i < n; ++i) out.put(b[n - 1 - i]);  // little-endian host -> big endian
    };
    const float xyz[12] = {-20, -20, -1, 20, -20, 7, 20, 20, 7, -20, 20, -1};
    for (int i = 0; i < 4; ++i) {
      for (int k = 0; k < 3; ++k) put(&xyz[3 * i + k], 4);
      out.put(char(255));
    }
    const int16_t tris[2][3] = {{0, 1, 2}, {0, 2, 3}};
    for (const auto& t : tris) {
      const int32_t n = 3;
      put(&n, 4);
      for (int16_t i : t) put(&i, 2);
    }
  }
  const View v = FrontCamera();
  for (const char* name : {"plane.obj", "plane.ply", "plane_bin.ply", "plane_be.ply"}) {
    const TriangleMesh mesh = ReadMesh(dir / name);
    ASSERT_EQ(mesh.vertices.size(), 4u) << name;
    ASSERT_EQ(mesh.triangles.size(), 2u) << name;
    const FloatImage depth = DepthCaster::FromMesh(mesh).CastDepth(v);
    double max_err = 0;
    for (int y = 0; y < depth.height; ++y) {
      for (int x = 0; x < depth.width; ++x) {
        const double z = 3 / (1 - 0.2 * PixelRay(v, x, y).x());
        max_err = std::max(max_err, std::abs(depth.at(x, y) - z));
      }
    }
    EXPECT_LT(max_err, 1e-4) << name;
    std::printf("plane %s: max |z - analytic| = %.2e\n", name, max_err);
    const FloatImage mask = ValidityMask(depth);
    for (float m : mask.data) EXPECT_EQ(m, 1.f);
  }
  WriteText(dir / "bad.obj", "v 0 0 0\nv 1 0 0\nf 1 2 5\n");
  EXPECT_THROW(ReadMesh(dir / "bad.obj"), Error);
  WriteText(dir / "trunc.ply",
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nend_header\n0 0 0\n1 0\n");
  EXPECT_THROW(ReadMesh(dir / "trunc.ply"), Error);
  EXPECT_THROW(ReadMesh(dir / "mesh.stl"), Error);
}

TEST(SparseDepth, ProjectsTrackPointsWithVisibility) {
  Reconstruction model;
  Camera cam;
  cam.camera_id = 1;
  cam.model_id = 1;
  cam.width = 40;
  cam.height = 30;
  cam.params = {35, 38.5, 20.3, 14.8};
  model.cameras[1] = cam;
  Image im;
  im.image_id = 7;
  im.camera_id = 1;
  im.name = "a.png";
  const Eigen::Quaterniond q(Eigen::AngleAxisd(0.2, Eigen::Vector3d(0, 1, 0)));
  im.qvec = {q.w(), q.x(), q.y(), q.z()};
  im.tvec = {0.1, 0.2, 0.3};
  const std::vector<Eigen::Vector3d> pts = {{0, 0, 4}, {0.5, 0.2, 6}, {0.4, 0.1, 5}, {0, 0, -3}, {30, 0, 4}};
  for (size_t i = 0; i < pts.size(); ++i) {
    Point3D p;
    p.point3D_id = 100 + i;
    p.xyz = {pts[i].x(), pts[i].y(), pts[i].z()};
    model.points3D[p.point3D_id] = p;
  }
  // Observes 100 (twice), 101, 103 (behind), 104 (outside); not 102 (invisible).
  for (uint64_t id : {100, 101, 100, 103, 104}) im.points2D.push_back({1, 1, id});
  im.points2D.push_back({1, 1, kInvalidPoint3DId});
  model.images[7] = im;
  const View view = model.ViewOf(7);
  const auto samples = ProjectTrackPoints(model, 7, view);
  ASSERT_EQ(samples.size(), 2u);
  for (const DepthSample& s : samples) {
    const Eigen::Vector3d Xc = view.R * pts[s.point3D_id - 100] + view.t;
    EXPECT_NEAR(s.z, Xc.z(), 1e-5);
    EXPECT_NEAR(s.u, 35 * Xc.x() / Xc.z() + 20.3, 1e-4);
    EXPECT_NEAR(s.v, 38.5 * Xc.y() / Xc.z() + 14.8, 1e-4);
  }
  EXPECT_EQ(samples[0].point3D_id, 100u);
  const FloatImage map = SparseDepthMap(samples, 40, 30);
  EXPECT_FLOAT_EQ(map.at(int(samples[0].u), int(samples[0].v)), samples[0].z);
  int nonzero = 0;
  for (float d : map.data) nonzero += d > 0;
  EXPECT_EQ(nonzero, 2);
  // Two samples in one pixel: the nearer wins.
  const FloatImage both = SparseDepthMap({{3.2f, 4.7f, 5.f}, {3.9f, 4.1f, 2.f}}, 10, 10);
  EXPECT_EQ(both.at(3, 4), 2.f);
  EXPECT_THROW(ProjectTrackPoints(model, 8, view), Error);
}

TEST(DepthMetrics, KnownValues) {
  DepthErrorAccumulator acc;
  acc.Add(1.1, 1.0);  // rel 0.1, ratio 1.1
  acc.Add(3.0, 2.0);  // rel 0.5, ratio 1.5
  acc.Add(0.9, 1.0);  // rel 0.1
  acc.Add(4.0, 5.0);  // rel 0.2, ratio 1.25 (not < 1.25)
  acc.Add(0.0, 1.0);  // ignored (no prediction)
  acc.Add(1.0, 0.0);  // ignored (no reference)
  const DepthErrorStats s = acc.Stats();
  EXPECT_EQ(s.count, 4u);
  EXPECT_NEAR(s.abs_rel, (0.1 + 0.5 + 0.1 + 0.2) / 4, 1e-12);
  EXPECT_NEAR(s.rmse, std::sqrt((0.01 + 1 + 0.01 + 1) / 4), 1e-12);
  EXPECT_NEAR(s.delta1, 0.5, 1e-12);
  FloatImage p(2, 1), g(2, 1);
  p.data = {2, 1};
  g.data = {1, 1};
  const DepthErrorStats d = CompareDepthMaps(p, g).Stats();
  EXPECT_NEAR(d.abs_rel, 0.5, 1e-12);
  EXPECT_NEAR(d.delta1, 0.5, 1e-12);
  DepthErrorAccumulator merged = acc;
  merged.Merge(CompareDepthMaps(p, g));
  EXPECT_EQ(merged.Stats().count, 6u);
  EXPECT_NEAR(merged.Stats().abs_rel, (0.9 + 1.0) / 6, 1e-12);
  EXPECT_NEAR(CompareDepthAtSamples(p, {{0.5f, 0.5f, 1.f}, {1.9f, 0.2f, 2.f}}).Stats().abs_rel, (1 + 0.5) / 2, 1e-12);
  EXPECT_THROW(CompareDepthMaps(p, FloatImage(1, 2)), Error);
}

}  // namespace
}  // namespace smokegs::priors
