#include "common/eval/trajectory_metrics.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <vector>

#include "common/io/trajectory_io.h"

namespace hislam {
namespace {

constexpr int64_t kSecond = 1000000000;

So3d RotZ(double angle) { return So3d::Exp(Eigen::Vector3d(0, 0, angle)); }

Trajectory FromPositions(const std::vector<Eigen::Vector3d>& positions, int64_t t0 = 0,
                         int64_t step = kSecond) {
  Trajectory trajectory;
  for (size_t i = 0; i < positions.size(); ++i) {
    trajectory.push_back({t0 + static_cast<int64_t>(i) * step, Se3d(So3d(), positions[i])});
  }
  return trajectory;
}

// A random, well-spread trajectory with varying orientation.
Trajectory RandomTrajectory(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  Trajectory trajectory;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    position += 0.2 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
    const So3d rotation = So3d::Exp(0.5 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)));
    trajectory.push_back({1341847980000000000 + i * 33333333, Se3d(rotation, position)});
  }
  return trajectory;
}

Trajectory Transform(const Sim3d& target_from_source, const Trajectory& trajectory) {
  Trajectory out = trajectory;
  for (StampedPose& pose : out) {
    pose.world_from_camera = Se3d(target_from_source.rotation() * pose.world_from_camera.rotation(),
                                  target_from_source * pose.world_from_camera.translation());
  }
  return out;
}

TEST(TrajectoryMetricsTest, GivesZeroErrorForIdenticalTrajectories) {
  const Trajectory t = RandomTrajectory(50, 1);
  for (const TrajectoryAlignment alignment :
       {TrajectoryAlignment::kNone, TrajectoryAlignment::kSe3, TrajectoryAlignment::kSim3}) {
    TrajectoryEvaluationOptions options;
    options.alignment = alignment;
    const absl::StatusOr<TrajectoryEvaluation> r = EvaluateTrajectory(t, t, options);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->matched(), 50);
    EXPECT_LT(r->ate_m.rmse, 1e-12);
    EXPECT_LT(r->ate_m.max, 1e-12);
    EXPECT_NEAR(r->scale(), 1.0, 1e-12);
    EXPECT_EQ(r->rpe_translation_m.count, 49);
    EXPECT_LT(r->rpe_translation_m.rmse, 1e-12);
  }
}

// Hand-derived: reference (+-1, 0, 0), (0, +-1, 0); the estimate in the reference frame is the same with the
// x pair pushed out and the y pair pulled in by eps. By symmetry the optimal rotation is I and translation 0;
// the optimal scale is sum p.x / sum x.x = 4 / (4 + 4 eps^2) = 1 / (1 + eps^2). Residuals: eps (1 - eps) / (1
// + eps^2) for the x pair, eps (1 + eps) / (1 + eps^2) for the y pair, so RMSE^2 = eps^2 / (1 + eps^2), mean
// = median = eps / (1 + eps^2), std = eps^2 / (1 + eps^2). The estimate is then moved by an arbitrary Sim(3),
// which the alignment undoes.
TEST(TrajectoryMetricsTest, MatchesHandDerivedSim3Example) {
  const double eps = 0.1;
  const std::vector<Eigen::Vector3d> ref_positions = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}};
  const std::vector<Eigen::Vector3d> est_in_ref = {
      {1 + eps, 0, 0}, {-1 - eps, 0, 0}, {0, 1 - eps, 0}, {0, -1 + eps, 0}};
  const Sim3d est_from_ref(So3d::Exp(Eigen::Vector3d(0.3, -1.2, 0.7)), Eigen::Vector3d(5, -2, 1), 0.25);
  const Trajectory ref = FromPositions(ref_positions);
  const Trajectory est = Transform(est_from_ref, FromPositions(est_in_ref));

  const absl::StatusOr<TrajectoryEvaluation> r = EvaluateTrajectory(ref, est);
  ASSERT_TRUE(r.ok()) << r.status();
  const double d = 1 + eps * eps;
  EXPECT_EQ(r->matched(), 4);
  EXPECT_NEAR(r->ate_m.rmse, eps / std::sqrt(d), 1e-12);
  EXPECT_NEAR(r->ate_m.mean, eps / d, 1e-12);
  EXPECT_NEAR(r->ate_m.median, eps / d, 1e-12);
  EXPECT_NEAR(r->ate_m.std, eps * eps / d, 1e-12);
  EXPECT_NEAR(r->ate_m.min, eps * (1 - eps) / d, 1e-12);
  EXPECT_NEAR(r->ate_m.max, eps * (1 + eps) / d, 1e-12);
  EXPECT_NEAR(r->ate_m.sse, 4 * eps * eps / d, 1e-12);
  // reference_from_estimate = scale(1 / d) * ref_from_est.
  EXPECT_NEAR(r->scale(), (1.0 / d) / 0.25, 1e-10);
}

TEST(TrajectoryMetricsTest, MatchesHandDerivedUnalignedExample) {
  // No alignment: errors 1, 2, 2 -> RMSE sqrt(3), mean 5/3, median 2.
  const Trajectory ref = FromPositions({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}});
  const Trajectory est = FromPositions({{0, 0, 1}, {1, 2, 0}, {2, 0, -2}});
  TrajectoryEvaluationOptions options;
  options.alignment = TrajectoryAlignment::kNone;
  const absl::StatusOr<TrajectoryEvaluation> r = EvaluateTrajectory(ref, est, options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_NEAR(r->ate_m.rmse, std::sqrt(3.0), 1e-12);
  EXPECT_NEAR(r->ate_m.mean, 5.0 / 3.0, 1e-12);
  EXPECT_NEAR(r->ate_m.median, 2.0, 1e-12);
  EXPECT_EQ(r->scale(), 1.0);
  // RPE: relative translations (1, 2, -1) vs (1, 0, 0) and (1, -2, -2) vs (1, 0, 0) (identity rotations).
  ASSERT_EQ(r->rpe_errors_m.size(), 2u);
  EXPECT_NEAR(r->rpe_errors_m[0], std::sqrt(5.0), 1e-12);
  EXPECT_NEAR(r->rpe_errors_m[1], std::sqrt(8.0), 1e-12);
}

// Noise m_k is projected onto the orthogonal complement of the Sim(3) tangent space at the estimate (the
// alignment's normal equations: sum m = 0, sum x x m = 0, sum x . m = 0), so the optimal alignment of the
// estimate is exactly the transform applied to it and the expected RMSE is sqrt(mean |m_k|^2), computed here
// from the noise alone.
void CheckProjectedNoise(bool with_scale) {
  const int n = 300;
  const Trajectory clean = RandomTrajectory(n, 3);  // the estimate, expressed in the reference frame
  std::mt19937_64 rng(11);
  std::normal_distribution<double> normal(0.0, 0.05);
  Eigen::VectorXd noise(3 * n);
  for (int i = 0; i < 3 * n; ++i) noise[i] = normal(rng);
  const int constraints = with_scale ? 7 : 6;
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(constraints, 3 * n);
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d x = clean[k].world_from_camera.translation();
    a.block<3, 3>(0, 3 * k).setIdentity();                    // translation
    a.block<3, 3>(3, 3 * k) = So3d::Hat(x);                   // rotation: x cross m
    if (with_scale) a.block<1, 3>(6, 3 * k) = x.transpose();  // scale: x . m
  }
  const Eigen::VectorXd projected = noise - a.transpose() * (a * a.transpose()).ldlt().solve(a * noise);
  ASSERT_LT((a * projected).norm(), 1e-9);

  Trajectory ref = clean;
  double expected_sse = 0.0;
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d m = projected.segment<3>(3 * k);
    ref[k].world_from_camera.translation() += m;
    expected_sse += m.squaredNorm();
  }
  const Sim3d est_from_ref(So3d::Exp(Eigen::Vector3d(-0.4, 0.9, 2.0)), Eigen::Vector3d(-3, 4, 0.5),
                           with_scale ? 3.7 : 1.0);
  const Trajectory est = Transform(est_from_ref, clean);

  TrajectoryEvaluationOptions options;
  options.alignment = with_scale ? TrajectoryAlignment::kSim3 : TrajectoryAlignment::kSe3;
  const absl::StatusOr<TrajectoryEvaluation> r = EvaluateTrajectory(ref, est, options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->matched(), n);
  EXPECT_NEAR(r->ate_m.rmse, std::sqrt(expected_sse / n), 1e-9);
  EXPECT_NEAR(r->ate_m.sse, expected_sse, 1e-8);
  EXPECT_NEAR(r->scale(), 1.0 / est_from_ref.scale(), 1e-9);
  const Sim3d expected = est_from_ref.Inverse();
  EXPECT_LT((r->reference_from_estimate.Matrix() - expected.Matrix()).cwiseAbs().maxCoeff(), 1e-8);
}

TEST(TrajectoryMetricsTest, RecoversKnownSim3AndNoiseRmse) { CheckProjectedNoise(/*with_scale=*/true); }
TEST(TrajectoryMetricsTest, RecoversKnownSe3AndNoiseRmse) { CheckProjectedNoise(/*with_scale=*/false); }

TEST(TrajectoryMetricsTest, Se3AlignmentDoesNotCorrectScale) {
  const Trajectory ref = RandomTrajectory(40, 5);
  const Trajectory est = Transform(Sim3d(So3d(), Eigen::Vector3d::Zero(), 0.5), ref);
  TrajectoryEvaluationOptions sim3, se3;
  se3.alignment = TrajectoryAlignment::kSe3;
  const absl::StatusOr<TrajectoryEvaluation> a = EvaluateTrajectory(ref, est, sim3);
  const absl::StatusOr<TrajectoryEvaluation> b = EvaluateTrajectory(ref, est, se3);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_LT(a->ate_m.rmse, 1e-12);
  EXPECT_NEAR(a->scale(), 2.0, 1e-12);
  EXPECT_GT(b->ate_m.rmse, 0.1);
  EXPECT_EQ(b->scale(), 1.0);
}

TEST(TrajectoryMetricsTest, ComputesRelativePoseErrorInTheLocalFrame) {
  // E = (Q0^-1 Q1)^-1 (P0^-1 P1). Q1 = (I, (1,0,0)), P1 = (Rz(90), (2,0,0)): Q_rel^-1 P_rel = (Rz(90),
  // (1,0,0)), so the error is 1 (the other order, P_rel Q_rel^-1, would give |(2,-1,0)| = sqrt(5)).
  Trajectory ref = FromPositions({{0, 0, 0}, {1, 0, 0}});
  Trajectory est = ref;
  est[1].world_from_camera = Se3d(RotZ(M_PI / 2), Eigen::Vector3d(2, 0, 0));
  TrajectoryEvaluationOptions options;
  options.alignment = TrajectoryAlignment::kNone;
  absl::StatusOr<TrajectoryEvaluation> r = EvaluateTrajectory(ref, est, options);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->rpe_errors_m.size(), 1u);
  EXPECT_NEAR(r->rpe_errors_m[0], 1.0, 1e-12);

  // A rotated first estimate pose turns the relative motion: P0 = (Rz(90), 0), P1 = (Rz(90), (0,2,0)) gives
  // P_rel = (I, (2,0,0)) and error |(1,0,0)| = 1, while the ATE of pose 1 is |(1,0,0) - (0,2,0)| = sqrt(5).
  est[0].world_from_camera = Se3d(RotZ(M_PI / 2), Eigen::Vector3d::Zero());
  est[1].world_from_camera = Se3d(RotZ(M_PI / 2), Eigen::Vector3d(0, 2, 0));
  r = EvaluateTrajectory(ref, est, options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_NEAR(r->rpe_errors_m[0], 1.0, 1e-12);
  EXPECT_NEAR(r->ate_errors_m[1], std::sqrt(5.0), 1e-12);
}

TEST(TrajectoryMetricsTest, RelativePoseErrorUsesTheAlignmentScale) {
  // Straight line with 1 m steps against 0.5 m steps, unaligned: every relative error is 0.5 m.
  const Trajectory ref = FromPositions({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}, {4, 0, 0}});
  const Trajectory est = FromPositions({{0, 0, 0}, {0.5, 0, 0}, {1.0, 0, 0}, {1.5, 0, 0}, {2.0, 0, 0}});
  TrajectoryEvaluationOptions none;
  none.alignment = TrajectoryAlignment::kNone;
  absl::StatusOr<TrajectoryEvaluation> r = EvaluateTrajectory(ref, est, none);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_NEAR(r->rpe_translation_m.rmse, 0.5, 1e-12);
  EXPECT_EQ(r->rpe_translation_m.count, 4);
  // Sim(3) of collinear points is degenerate for the rotation about the line; use a planar zig-zag instead.
  const Trajectory ref2 = FromPositions({{0, 0, 0}, {1, 1, 0}, {2, 0, 0}, {3, 1, 0}, {4, 0, 1}});
  const Trajectory est2 = Transform(Sim3d(So3d(), Eigen::Vector3d(1, 2, 3), 0.5), ref2);
  r = EvaluateTrajectory(ref2, est2);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_LT(r->rpe_translation_m.rmse, 1e-12);
  r = EvaluateTrajectory(ref2, est2, none);
  ASSERT_TRUE(r.ok()) << r.status();
  // Unaligned, each relative step is half as long: error = 0.5 |step|.
  std::vector<double> expected;
  for (size_t i = 0; i + 1 < ref2.size(); ++i) {
    expected.push_back(
        0.5 * (ref2[i + 1].world_from_camera.translation() - ref2[i].world_from_camera.translation()).norm());
  }
  ASSERT_EQ(r->rpe_errors_m.size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) EXPECT_NEAR(r->rpe_errors_m[i], expected[i], 1e-12);
}

TEST(TrajectoryMetricsTest, UsesEveryDeltaFramesForRelativePoseError) {
  const Trajectory ref = RandomTrajectory(11, 9);
  TrajectoryEvaluationOptions options;
  options.rpe_delta_frames = 3;  // pairs (0,3), (3,6), (6,9)
  const absl::StatusOr<TrajectoryEvaluation> r = EvaluateTrajectory(ref, ref, options);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->rpe_translation_m.count, 3);
  options.rpe_delta_frames = 0;
  EXPECT_FALSE(EvaluateTrajectory(ref, ref, options).ok());
}

TEST(TrajectoryMetricsTest, EvaluatesOnlyAssociatedPosesWhenRatesDiffer) {
  // Reference at 100 Hz; estimate at 10 Hz, 2 ms late, with a 0.5 scale. Every estimate pose matches.
  Trajectory ref;
  for (int i = 0; i < 300; ++i) {
    const double t = 0.01 * i;
    ref.push_back({i * 10000000LL, Se3d(RotZ(t), Eigen::Vector3d(std::cos(t), std::sin(2 * t), 0.1 * t))});
  }
  Trajectory est;
  for (int i = 0; i < 30; ++i) {
    StampedPose pose = ref[10 * i];
    pose.timestamp_ns += 2000000;
    est.push_back(pose);
  }
  est = Transform(Sim3d(So3d(), Eigen::Vector3d(0.1, 0, 0), 0.5), est);
  const absl::StatusOr<TrajectoryEvaluation> r = EvaluateTrajectory(ref, est);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->matched(), 30);
  EXPECT_LT(r->ate_m.rmse, 1e-12);
  EXPECT_NEAR(r->scale(), 2.0, 1e-12);
}

TEST(TrajectoryMetricsTest, ReportsDegenerateAlignment) {
  const Trajectory ref = FromPositions({{0, 0, 0}, {1, 0, 0}});
  const absl::StatusOr<TrajectoryEvaluation> r = EvaluateTrajectory(ref, ref);
  // Two points cannot fix a Sim(3) (rotation about their line is free).
  EXPECT_FALSE(r.ok());
}

TEST(TrajectoryMetricsTest, ParsesAlignmentNames) {
  EXPECT_EQ(*ParseTrajectoryAlignment("sim3"), TrajectoryAlignment::kSim3);
  EXPECT_EQ(*ParseTrajectoryAlignment("se3"), TrajectoryAlignment::kSe3);
  EXPECT_EQ(*ParseTrajectoryAlignment("none"), TrajectoryAlignment::kNone);
  EXPECT_FALSE(ParseTrajectoryAlignment("Sim3").ok());
}

// An estimate that is exact piece by piece, each piece of 10 poses in its own similarity frame (a reference
// assembled from fragments, seen from the estimate): one alignment leaves large errors, the segmented
// evaluation none.
TEST(TrajectoryMetricsTest, SegmentedEvaluationAlignsEachPieceAlone) {
  const Trajectory reference = RandomTrajectory(25, 5);
  Trajectory estimate;
  for (int piece = 0; piece < 3; ++piece) {
    const Sim3d frame(RotZ(0.3 * piece + 0.1), Eigen::Vector3d(piece, -2.0 * piece, 0.5), 0.5 + 0.4 * piece);
    const Trajectory part(reference.begin() + 10 * piece,
                          reference.begin() + std::min<size_t>(10 * piece + 10, reference.size()));
    const Trajectory moved = Transform(frame, part);
    estimate.insert(estimate.end(), moved.begin(), moved.end());
  }
  const absl::StatusOr<TrajectoryEvaluation> whole = EvaluateTrajectory(reference, estimate);
  ASSERT_TRUE(whole.ok()) << whole.status();
  EXPECT_GT(whole->ate_m.rmse, 0.1);
  const absl::StatusOr<std::vector<TrajectorySegment>> segments =
      EvaluateTrajectorySegments(reference, estimate, 10);
  ASSERT_TRUE(segments.ok()) << segments.status();
  ASSERT_EQ(segments->size(), 3u);
  EXPECT_EQ((*segments)[1].first_reference, 10);
  EXPECT_EQ((*segments)[1].last_reference, 19);
  EXPECT_EQ((*segments)[2].last_reference, 24);
  const ErrorStatistics pooled = PooledAte(*segments);
  EXPECT_EQ(pooled.count, 25);
  EXPECT_LT(pooled.rmse, 1e-9);

  // A remainder of fewer than 3 poses joins the piece before it; pieces shorter than 3 are refused.
  const Trajectory shorter(reference.begin(), reference.begin() + 22);
  const absl::StatusOr<std::vector<TrajectorySegment>> joined =
      EvaluateTrajectorySegments(shorter, shorter, 10);
  ASSERT_TRUE(joined.ok()) << joined.status();
  ASSERT_EQ(joined->size(), 2u);
  EXPECT_EQ(joined->back().last_reference, 21);
  EXPECT_FALSE(EvaluateTrajectorySegments(reference, estimate, 2).ok());

  // A sparse estimate (every 3rd pose, like keyframes) leaves the last piece with 2 poses unevaluated.
  Trajectory sparse;
  for (size_t k = 0; k < estimate.size(); k += 3) sparse.push_back(estimate[k]);
  const absl::StatusOr<std::vector<TrajectorySegment>> few =
      EvaluateTrajectorySegments(reference, sparse, 10);
  ASSERT_TRUE(few.ok()) << few.status();
  ASSERT_EQ(few->size(), 3u);
  EXPECT_TRUE((*few)[0].evaluated && (*few)[1].evaluated);
  EXPECT_FALSE((*few)[2].evaluated);
  EXPECT_EQ((*few)[2].evaluation.matched(), 2);
  EXPECT_EQ(PooledAte(*few).count, 7);

  // A reference sparser than the estimate (every 3rd pose; mocap is the denser one in practice, either side
  // may be): the pieces use the pairs of the one whole association, each reference pose once.
  Trajectory coarse;
  for (size_t k = 0; k < reference.size(); k += 3) coarse.push_back(reference[k]);
  const absl::StatusOr<TrajectoryEvaluation> coarse_whole = EvaluateTrajectory(coarse, estimate);
  const absl::StatusOr<std::vector<TrajectorySegment>> coarse_pieces =
      EvaluateTrajectorySegments(coarse, estimate, 3);
  ASSERT_TRUE(coarse_whole.ok() && coarse_pieces.ok()) << coarse_pieces.status();
  EXPECT_EQ(PooledAte(*coarse_pieces).count, coarse_whole->matched());
}

TEST(TrajectoryMetricsTest, EvaluatesRealTumGroundTruthAgainstItsFrameSubset) {
  // groundtruth_at_frames.txt holds the mocap pose interpolated at the 17 image stamps; the first image is
  // 0.067 s before the first mocap sample, so evo's association (max 0.01 s) keeps 16 pairs. The remaining
  // time offsets are < 5 ms, i.e. a few millimetres of motion at most.
  const std::string dir = std::string(HISLAM_SHARED_DATA_DIR) + "/tum_fr3_long_office_17/";
  if (!std::filesystem::exists(dir)) GTEST_SKIP() << "shared test data not found at " << dir;
  const absl::StatusOr<TrajectoryEvaluation> r =
      EvaluateTumFiles(dir + "groundtruth.txt", dir + "groundtruth_at_frames.txt");
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->reference_poses, 8710);
  EXPECT_EQ(r->estimate_poses, 17);
  EXPECT_EQ(r->matched(), 16);
  EXPECT_TRUE(r->association.estimate_iterated);
  EXPECT_LT(r->ate_m.rmse, 0.005);
  EXPECT_NEAR(r->scale(), 1.0, 0.01);
}

TEST(TrajectoryMetricsTest, ReportsFileErrorsWithPath) {
  const absl::StatusOr<TrajectoryEvaluation> r =
      EvaluateTumFiles("/nonexistent/gt.txt", "/nonexistent/est.txt");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(std::string(r.status().message()).find("/nonexistent/gt.txt"), std::string::npos);
}

}  // namespace
}  // namespace hislam
