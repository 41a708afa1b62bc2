#include "smokegs/refine/sim3.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "smokegs/io/error.h"
#include "test_util.h"

namespace smokegs::refine {
namespace {

double RotationAngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = std::clamp(((a.transpose() * b).trace() - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / M_PI;
}

Sim3 RandomSim3(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1, 1);
  Sim3 s;
  s.scale = std::exp(1.5 * u(rng));  // 0.22 .. 4.5
  s.rotation = Eigen::Quaterniond(Eigen::Vector4d(u(rng), u(rng), u(rng), u(rng)).normalized()).toRotationMatrix();
  s.translation = Eigen::Vector3d(u(rng), u(rng), u(rng)) * 10.0;
  return s;
}

// Camera centres of a walk-around capture: a noisy ring with height variation.
std::vector<Eigen::Vector3d> RingCentres(size_t n, std::mt19937_64& rng) {
  std::normal_distribution<double> noise(0, 0.1);
  std::vector<Eigen::Vector3d> c;
  for (size_t i = 0; i < n; ++i) {
    const double a = 2 * M_PI * double(i) / double(n);
    c.emplace_back(3 * std::cos(a) + noise(rng), 3 * std::sin(a) + noise(rng), 0.5 * std::sin(3 * a) + noise(rng));
  }
  return c;
}

TEST(Sim3, UmeyamaRecoversExactTransform) {
  std::mt19937_64 rng(7);
  const Sim3 truth = RandomSim3(rng);
  const auto src = RingCentres(12, rng);
  std::vector<Eigen::Vector3d> dst;
  for (const auto& p : src) dst.push_back(truth * p);
  const Sim3 est = EstimateSim3Umeyama(src, dst);
  EXPECT_NEAR(est.scale / truth.scale, 1.0, 1e-12);
  EXPECT_LT(RotationAngleDeg(est.rotation, truth.rotation), 1e-9);
  EXPECT_LT((est.translation - truth.translation).norm(), 1e-9 * truth.translation.norm());
  // Inverse undoes it.
  EXPECT_LT((est.Inverse() * (est * src[3]) - src[3]).norm(), 1e-12);
}

// The done-when: a random similarity with 10 % outlier cameras recovered to 1e-3
// relative; inliers carry small noise, outliers are displaced by 20-50 % of the extent.
TEST(Sim3, RobustAlignmentWithTenPercentOutliers) {
  for (uint64_t seed : {1u, 2u, 3u, 4u, 5u}) {
    std::mt19937_64 rng(seed);
    const Sim3 truth = RandomSim3(rng);
    const size_t n = 60;
    const auto src = RingCentres(n, rng);
    std::normal_distribution<double> noise(0, 1e-4);  // in target units per extent
    std::uniform_real_distribution<double> u(-1, 1);
    std::vector<Eigen::Vector3d> dst;
    std::vector<bool> is_outlier(n, false);
    const double extent = 3.0 * truth.scale;
    for (size_t i = 0; i < n; ++i) {
      Eigen::Vector3d p = truth * src[i];
      p += extent * Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      if (i % 10 == 3) {  // 10 % outliers
        is_outlier[i] = true;
        Eigen::Vector3d dir(u(rng), u(rng), u(rng));
        p += extent * (0.2 + 0.3 * std::abs(u(rng))) * dir.normalized();
      }
      dst.push_back(p);
    }
    const Sim3AlignmentResult r = AlignPointSets(src, dst);
    const double rel_scale = std::abs(r.sim3.scale / truth.scale - 1.0);
    const double rot_rad = RotationAngleDeg(r.sim3.rotation, truth.rotation) * M_PI / 180.0;
    // Translation error relative to the extent of the aligned cameras.
    const double rel_t = (r.sim3.translation - truth.translation).norm() / extent;
    EXPECT_LT(rel_scale, 1e-3) << "seed " << seed;
    EXPECT_LT(rot_rad, 1e-3) << "seed " << seed;
    EXPECT_LT(rel_t, 1e-3) << "seed " << seed;
    EXPECT_EQ(r.num_inliers, n - n / 10) << "seed " << seed;
    for (size_t i = 0; i < n; ++i) EXPECT_EQ(bool(r.inlier[i]), !is_outlier[i]) << i;
    EXPECT_LT(r.rms_inliers, 3e-4 * extent);
    EXPECT_GT(r.rms_all, 10 * r.rms_inliers);
    // The plain closed form on all matches is visibly worse: the robust stages matter.
    const Sim3 naive = EstimateSim3Umeyama(src, dst);
    EXPECT_GT(
        std::abs(naive.scale / truth.scale - 1.0) + RotationAngleDeg(naive.rotation, truth.rotation) * M_PI / 180.0,
        5 * (rel_scale + rot_rad));
    std::printf(
        "seed %llu: scale err %.2e rot err %.2e rad t err %.2e (rel), rms %.3g, %zu/%zu "
        "inliers, naive scale err %.2e\n",
        (unsigned long long)seed, rel_scale, rot_rad, rel_t, r.rms_inliers, r.num_inliers, n,
        std::abs(naive.scale / truth.scale - 1.0));
  }
}

TEST(Sim3, DegenerateInputIsAnError) {
  std::vector<Eigen::Vector3d> two = {{0, 0, 0}, {1, 0, 0}};
  EXPECT_THROW(AlignPointSets(two, two), Error);
  std::vector<Eigen::Vector3d> line;
  for (int i = 0; i < 10; ++i) line.emplace_back(i, 2 * i, -i);
  EXPECT_ERROR_CONTAINS(AlignPointSets(line, line), "collinear");
  std::vector<Eigen::Vector3d> same(5, Eigen::Vector3d(1, 2, 3));
  EXPECT_THROW(AlignPointSets(same, same), Error);
  std::vector<Eigen::Vector3d> three = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  EXPECT_THROW(AlignPointSets(three, two), Error);  // size mismatch
  EXPECT_NO_THROW(AlignPointSets(three, three));
}

Reconstruction RingModel(size_t n, std::mt19937_64& rng, const Sim3& world_to_model) {
  Reconstruction model;
  Camera cam;
  cam.camera_id = 1;
  cam.model_id = 1;
  cam.width = 64;
  cam.height = 48;
  cam.params = {50, 50, 32, 24};
  model.cameras[1] = cam;
  const auto centres = RingCentres(n, rng);
  for (size_t i = 0; i < n; ++i) {
    // Look at the origin.
    const Eigen::Vector3d c = centres[i];
    const Eigen::Vector3d z = (-c).normalized();
    const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
    const Eigen::Vector3d y = z.cross(x);
    Eigen::Matrix3d R;
    R.row(0) = x;
    R.row(1) = y;
    R.row(2) = z;
    Image image;
    image.image_id = uint32_t(i + 1);
    image.camera_id = 1;
    image.name = "frame_" + std::to_string(i) + ".jpg";
    image.qvec = RotationToQuaternion(R);
    const Eigen::Vector3d t = -R * c;
    image.tvec = {t.x(), t.y(), t.z()};
    model.images[image.image_id] = image;
  }
  Point3D p;
  p.point3D_id = 1;
  p.xyz = {0.1, 0.2, 0.3};
  model.points3D[1] = p;
  return TransformReconstruction(model, world_to_model);
}

TEST(Sim3, AlignsModelToReferenceCamerasByName) {
  std::mt19937_64 rng(11);
  const Sim3 arbitrary = RandomSim3(rng);  // the SfM run's frame and scale
  Reconstruction reference_model = RingModel(20, rng, Sim3{});
  std::vector<View> reference;
  for (const auto& [id, image] : reference_model.images) {
    View v = reference_model.ViewOf(id);
    v.name = std::filesystem::path(image.name).stem().string() + ".png";  // renamed by a dehazer
    reference.push_back(v);
  }
  const Reconstruction sfm = TransformReconstruction(reference_model, arbitrary);
  const ModelAlignment a = AlignModelToCameras(sfm, reference, {}, "sfm");
  EXPECT_EQ(a.matches.size(), 20u);
  EXPECT_EQ(a.result.num_inliers, 20u);
  const Reconstruction aligned = TransformReconstruction(sfm, a.result.sim3);
  for (const auto& [id, image] : aligned.images) {
    const Image& ref = reference_model.images.at(id);
    EXPECT_LT((image.Center() - ref.Center()).norm(), 1e-9);
    EXPECT_LT(RotationAngleDeg(image.Rotation(), ref.Rotation()), 1e-7);
  }
  EXPECT_NEAR(aligned.points3D.at(1).xyz[0], 0.1, 1e-9);
  EXPECT_NEAR(aligned.points3D.at(1).xyz[2], 0.3, 1e-9);

  // Two matched names only: a clear error naming the model.
  std::vector<View> few(reference.begin(), reference.begin() + 2);
  EXPECT_ERROR_CONTAINS(AlignModelToCameras(sfm, few, {}, "sfm_model"), "sfm_model", "at least 3");
  Reconstruction empty = sfm;
  empty.images.clear();
  EXPECT_THROW(AlignModelToCameras(empty, reference, {}, "empty"), Error);
}

}  // namespace
}  // namespace smokegs::refine
