// The weight-free matcher and the two-view geometry on real images: pairs of the TUM
// fr3/long_office_household subset in ../shared/data (about 1 s apart, 2-4 degrees and 0.1-0.4 m), checked
// against the motion-capture relative poses.
#include <gtest/gtest.h>
#include <torch/types.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "common/camera/image_resize.h"
#include "common/camera/image_tensor.h"
#include "common/camera/pinhole_camera.h"
#include "common/camera/projection_tensor.h"
#include "common/datasets/dataset_factory.h"
#include "common/tracking/correlation_matcher.h"
#include "common/tracking/two_view_geometry.h"

namespace hislam {
namespace {

struct RealPairs {
  std::vector<Frame> frames;
  PinholeIntrinsics intrinsics;  // of the 512x384 tracking images
  std::vector<torch::Tensor> images;
};

absl::StatusOr<RealPairs> LoadTum(const std::string& folder) {
  auto reader = CreateDatasetReader("tum", folder, DatasetOptions());
  if (!reader.ok()) return reader.status();
  auto geometry = ComputeResizeGeometry(640, 480);
  if (!geometry.ok()) return geometry.status();
  RealPairs out;
  out.intrinsics = ResizeIntrinsics((*reader)->calibration().intrinsics, *geometry);
  for (;;) {
    auto frame = (*reader)->Next();
    if (!frame.ok()) return frame.status();
    if (!frame->has_value()) break;
    auto resized = ApplyResize((*frame)->rgb, *geometry);
    if (!resized.ok()) return resized.status();
    out.images.push_back(RgbImageToTensor(*resized));
    out.frames.push_back(std::move(**frame));
  }
  return out;
}

TEST(RealPairTest, TwoViewGeometryOfMatchedTumPairsAgreesWithMocap) {
  const std::string folder = std::string(HISLAM_SHARED_DATA_DIR) + "/tum_fr3_long_office_17";
  if (!std::filesystem::exists(folder + "/rgb.txt")) GTEST_SKIP() << "shared data absent: " << folder;
  auto data = LoadTum(folder);
  ASSERT_TRUE(data.ok()) << data.status();
  auto matcher = CorrelationMatcher::Create(CorrelationMatcherOptions{});
  ASSERT_TRUE(matcher.ok());
  std::vector<FrameFeatures> features;
  for (const torch::Tensor& image : data->images) {
    auto f = (*matcher)->ComputeFeatures(image);
    ASSERT_TRUE(f.ok()) << f.status();
    features.push_back(*f);
  }
  std::vector<const FrameFeatures*> table;
  for (const FrameFeatures& f : features) table.push_back(&f);
  const int64_t h = 384 / 8, w = 512 / 8;
  const PinholeIntrinsics k8 = ScaleIntrinsics(data->intrinsics, 1.0 / 8, 1.0 / 8);
  const torch::Tensor intrinsics8 = IntrinsicsTensor(k8, torch::kCPU, torch::kDouble);
  const std::vector<std::pair<int, int>> pairs = {{1, 2}, {2, 3}, {3, 4}, {1, 3}, {8, 9}, {9, 10}};
  std::vector<double> rotation_errors;
  for (auto [i, j] : pairs) {
    ASSERT_TRUE(data->frames[i].world_from_camera && data->frames[j].world_from_camera);
    const Se3d truth = data->frames[j].world_from_camera->Inverse() * *data->frames[i].world_from_camera;
    MatchRequest request;
    request.ii = torch::tensor({int64_t{i}}, torch::kLong);
    request.jj = torch::tensor({int64_t{j}}, torch::kLong);
    request.coords = PixelGrid(h, w, torch::kCPU, torch::kFloat)->unsqueeze(0).contiguous();
    auto match = (*matcher)->Match(request, table);
    ASSERT_TRUE(match.ok()) << match.status();
    const torch::Tensor flow = match->targets[0] - request.coords[0];
    const torch::Tensor conf = std::get<0>(match->weights[0].min(-1));
    auto two_view =
        EstimateTwoViewGeometry(match->targets[0].to(torch::kDouble), match->weights[0].to(torch::kDouble),
                                intrinsics8, TwoViewOptions());
    double rotation_error = -1, direction_error = -1;
    if (two_view.ok()) {
      rotation_error =
          (two_view->second_from_first.rotation().Inverse() * truth.rotation()).Log().norm() * 180 / M_PI;
      const Eigen::Vector3d t = two_view->second_from_first.translation().normalized();
      direction_error =
          std::acos(std::clamp(t.dot(truth.translation().normalized()), -1.0, 1.0)) * 180 / M_PI;
    }
    std::printf(
        "[real] pair %d-%d: truth %.1f deg %.2f m; confident %lld, flow median %.2f; two-view %s rot err "
        "%.2f deg, "
        "dir err %.1f deg, inliers %lld, parallax %.2f\n",
        i, j, truth.rotation().Log().norm() * 180 / M_PI, truth.translation().norm(),
        static_cast<long long>((conf > 0.5).sum().item<int64_t>()), flow.norm(2, -1).median().item<float>(),
        two_view.ok() ? "ok" : std::string(two_view.status().message()).c_str(), rotation_error,
        direction_error, two_view.ok() ? static_cast<long long>(two_view->inliers) : 0LL,
        two_view.ok() ? two_view->median_parallax_pixels : 0.0);
    // Measured (512x384, defaults): rotation 0.2-1.0 deg off and the direction 1-4 deg off on all pairs but
    // 9-10 (flow median 12 px at 1/8: 2.8 deg, 6.5 deg); without the matcher's global shift pair 3-4 fails
    // (7 confident pixels) and 9-10 is 4.9 deg off.
    ASSERT_TRUE(two_view.ok()) << i << "-" << j << ": " << two_view.status();
    EXPECT_LT(rotation_error, 3.5) << i << "-" << j;
    EXPECT_LT(direction_error, 8.0) << i << "-" << j;
    rotation_errors.push_back(rotation_error);
  }
  std::sort(rotation_errors.begin(), rotation_errors.end());
  EXPECT_LT(rotation_errors[rotation_errors.size() / 2], 1.0);
}

}  // namespace
}  // namespace hislam
