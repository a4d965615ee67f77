// End-to-end tests of the services as separate processes on 127.0.0.1 with ephemeral ports: hislam_mapper,
// hislam_backend and hislam_tracker are started as child processes, the client (clients/slam_client.h)
// streams generated sequences and the results are scored against their ground truth; bad requests get the
// right status codes and the services keep serving.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <thread>

#include "clients/slam_client.h"
#include "common/datasets/dataset_factory.h"
#include "common/eval/mesh_metrics.h"
#include "common/eval/trajectory_metrics.h"
#include "common/io/ply_io.h"
#include "common/io/trajectory_io.h"
#include "hislam/v1/backend_service.grpc.pb.h"
#include "hislam/v1/mapper_service.grpc.pb.h"
#include "proto/wire/convert.h"
#include "tests/services/service_process.h"
#include "tests/test_util/scratch_dir.h"

namespace hislam {
namespace {

using client::SlamClient;
using testing::ServiceProcess;

constexpr char kToken[] = "test-token-7f3a";
constexpr int kFrames = 40;

// The generated room at 320x240 (seed picks its texture and path); the tests stream its first kFrames.
std::string MakeSequence(const std::filesystem::path& dir, int seed) {
  const std::string out = (dir / ("seq" + std::to_string(seed))).string();
  const std::string command = std::string(HISLAM_SYNTH_BIN) + " --config " + HISLAM_SOURCE_DIR +
                              "/deploy/config/synth_default.yaml --out " + out +
                              " --width 320 --height 240 --seed " + std::to_string(seed) + " > /dev/null";
  EXPECT_EQ(std::system(command.c_str()), 0) << command;
  return out;
}

// A 320x240 pinhole camera for the tests that need a session but no sequence.
CameraCalibration SmallCalibration() {
  CameraCalibration calibration;
  calibration.width = 320;
  calibration.height = 240;
  calibration.intrinsics = {250.0, 250.0, 159.5, 119.5};
  return calibration;
}

class ServicesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::ScratchDir("services");
    token_file_ = (dir_ / "token").string();
    std::ofstream(token_file_) << kToken << "\n";
    config_ = std::string(HISLAM_SOURCE_DIR) + "/deploy/config/demo_cpu.yaml";
  }

  void StartServices(bool with_mapper, const std::vector<std::string>& tracker_flags = {}) {
    if (with_mapper) {
      auto mapper = ServiceProcess::Start(
          {HISLAM_MAPPER_BIN, "--listen", "127.0.0.1:0", "--config", config_, "--token-file", token_file_},
          (dir_ / "mapper.log").string());
      ASSERT_TRUE(mapper.ok()) << mapper.status();
      mapper_ = *std::move(mapper);
      auto backend = ServiceProcess::Start(
          {HISLAM_BACKEND_BIN, "--listen", "127.0.0.1:0", "--config", config_, "--token-file", token_file_},
          (dir_ / "backend.log").string());
      ASSERT_TRUE(backend.ok()) << backend.status();
      backend_ = *std::move(backend);
    }
    std::vector<std::string> argv = {HISLAM_TRACKER_BIN, "--listen", "127.0.0.1:0", "--config", config_,
                                     "--token-file",     token_file_};
    if (with_mapper) {
      argv.push_back("--mapper");
      argv.push_back(mapper_->address());
      argv.push_back("--backend");
      argv.push_back(backend_->address());
    }
    argv.insert(argv.end(), tracker_flags.begin(), tracker_flags.end());
    auto tracker = ServiceProcess::Start(argv, (dir_ / "tracker.log").string());
    ASSERT_TRUE(tracker.ok()) << tracker.status();
    tracker_ = *std::move(tracker);
  }

  std::unique_ptr<SlamClient> Client(const std::string& token = kToken) {
    client::ClientOptions options;
    options.address = tracker_->address();
    options.token = token;
    auto created = SlamClient::Create(options);
    EXPECT_TRUE(created.ok());
    return *std::move(created);
  }

  // Health of the tracker, polled until it serves (it waits for the mapper first).
  std::string WaitServing(SlamClient& client) {
    std::string status;
    for (int attempt = 0; attempt < 100; ++attempt) {
      absl::StatusOr<std::string> health = client.Health();
      if (health.ok()) status = *health;
      if (status == "SERVING") break;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return status;
  }

  std::filesystem::path dir_;
  std::string token_file_, config_;
  std::unique_ptr<ServiceProcess> mapper_, backend_, tracker_;
};

struct RunResult {
  std::string session_id;
  size_t poses = 0;
  double ate_m = -1.0;
  client::StreamSummary summary;
  std::optional<MeshMetrics> mesh;
};

// Watches a session's map versions (Slam.WatchMap) from its own thread until the final one or an error.
class MapWatcher {
 public:
  MapWatcher(const std::string& tracker_address, const std::string& session_id)
      : stub_(v1::Slam::NewStub(grpc::CreateChannel(tracker_address, grpc::InsecureChannelCredentials()))) {
    context_.AddMetadata("authorization", std::string("Bearer ") + kToken);
    v1::WatchMapRequest request;
    request.set_session_id(session_id);
    thread_ = std::thread([this, request] {
      auto reader = stub_->WatchMap(&context_, request);
      v1::MapVersion version;
      while (reader->Read(&version)) versions_.push_back(version);
      status_ = reader->Finish();
    });
  }
  // The versions seen, once the watch ended (it ends by itself after the final version).
  const std::vector<v1::MapVersion>& Join() {
    thread_.join();
    return versions_;
  }
  const grpc::Status& status() const { return status_; }

 private:
  std::unique_ptr<v1::Slam::Stub> stub_;
  grpc::ClientContext context_;
  std::vector<v1::MapVersion> versions_;
  grpc::Status status_;
  std::thread thread_;
};

// Streams the sequence in `dataset` while watching the map versions, pulls trajectory and mesh, scores both
// against the ground truth.
void StreamAndScore(SlamClient& client, const std::string& tracker_address, const std::string& dataset,
                    RunResult* result) {
  DatasetOptions options;
  options.load_depth = false;
  options.max_frames = kFrames;
  auto reader = CreateDatasetReader("replica", dataset, options);
  ASSERT_TRUE(reader.ok()) << reader.status();
  auto session = client.CreateSession((*reader)->calibration());
  ASSERT_TRUE(session.ok()) << session.status();
  result->session_id = session->session_id;
  MapWatcher watcher(tracker_address, session->session_id);
  auto summary = client.StreamFrames(session->session_id, **reader, {});
  ASSERT_TRUE(summary.ok()) << summary.status();
  result->summary = *summary;
  // The watch saw the map grow and ended at the final version, which GetMesh then reports.
  const std::vector<v1::MapVersion>& versions = watcher.Join();
  EXPECT_TRUE(watcher.status().ok()) << watcher.status().error_message();
  ASSERT_GE(versions.size(), 2u);
  for (size_t k = 1; k < versions.size(); ++k) {
    EXPECT_GT(versions[k].version(), versions[k - 1].version());
    EXPECT_GE(versions[k].keyframes(), versions[k - 1].keyframes());
    EXPECT_FALSE(versions[k - 1].final());
  }
  EXPECT_TRUE(versions.back().final());
  std::printf("map versions watched %zu, last %lld with %lld keyframes\n", versions.size(),
              static_cast<long long>(versions.back().version()),
              static_cast<long long>(versions.back().keyframes()));
  EXPECT_EQ(versions.back().keyframes(), summary->keyframes);
  bool final = false;
  auto trajectory = client.GetTrajectory(session->session_id, false, &final);
  ASSERT_TRUE(trajectory.ok()) << trajectory.status();
  EXPECT_TRUE(final);
  result->poses = trajectory->size();
  auto ground_truth = ReadTumTrajectory(dataset + "/groundtruth.txt");
  ASSERT_TRUE(ground_truth.ok());
  auto evaluation = EvaluateTrajectory(*ground_truth, *trajectory, {});
  ASSERT_TRUE(evaluation.ok()) << evaluation.status();
  result->ate_m = evaluation->ate_m.rmse;
  int64_t version = 0;
  auto mesh = client.GetMesh(session->session_id, std::nullopt, &version);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_TRUE(mesh->has_value());
  EXPECT_GT(version, 0);
  EXPECT_EQ(version, versions.back().version());
  // The mesh is in the trajectory's frame: the trajectory's alignment takes it to the ground truth.
  TriangleMesh aligned = **mesh;
  for (Eigen::Vector3f& v : aligned.vertices) {
    v = (evaluation->reference_from_estimate * v.cast<double>()).cast<float>();
  }
  auto ground_truth_mesh = ReadPly(dataset + "/mesh.ply");
  ASSERT_TRUE(ground_truth_mesh.ok());
  auto metrics = EvaluateMesh(aligned, *ground_truth_mesh);
  ASSERT_TRUE(metrics.ok()) << metrics.status();
  result->mesh = *metrics;
  std::printf(
      "session %s frames %lld keyframes %lld ate_m %.4f mesh_accuracy_cm %.2f precision_pct %.1f "
      "round_trip_ms %.1f server_ms %.1f\n",
      result->session_id.c_str(), static_cast<long long>(result->summary.frames_answered),
      static_cast<long long>(result->summary.keyframes), result->ate_m, metrics->accuracy_cm,
      metrics->precision_pct, result->summary.mean_round_trip_ms, result->summary.mean_server_ms);
  // Nothing newer than what we have.
  auto again = client.GetMesh(session->session_id, version);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_FALSE(again->has_value());
  EXPECT_TRUE(client.CloseSession(session->session_id).ok());
}

TEST_F(ServicesTest, ClientStreamsASequenceAndGetsAccurateTrajectoryAndMesh) {
  const std::string dataset = MakeSequence(dir_, 1);
  StartServices(/*with_mapper=*/true);
  auto client = Client();
  ASSERT_EQ(WaitServing(*client), "SERVING");
  RunResult result;
  StreamAndScore(*client, tracker_->address(), dataset, &result);
  EXPECT_EQ(result.poses, static_cast<size_t>(kFrames));
  EXPECT_EQ(result.summary.frames_answered, kFrames);
  EXPECT_EQ(result.summary.frames_rejected, 0);
  EXPECT_GE(result.summary.keyframes, 4);
  // The room is about 4 m across; hislam_run reaches a few millimetres on the same clip.
  EXPECT_LT(result.ate_m, 0.02);
  ASSERT_TRUE(result.mesh.has_value());
  EXPECT_LT(result.mesh->accuracy_cm, 6.0);
  EXPECT_GT(result.mesh->precision_pct, 70.0);
  EXPECT_TRUE(tracker_->running());
  EXPECT_TRUE(mapper_->running());
  EXPECT_TRUE(backend_->running());
  EXPECT_EQ(tracker_->Terminate(), 0);
  EXPECT_EQ(mapper_->Terminate(), 0);
  EXPECT_EQ(backend_->Terminate(), 0);
}

TEST_F(ServicesTest, TwoClientsAtOnceGetIndependentCorrectResults) {
  const std::string first = MakeSequence(dir_, 1);
  const std::string second = MakeSequence(dir_, 2);
  StartServices(/*with_mapper=*/true);
  auto client_a = Client();
  auto client_b = Client();
  ASSERT_EQ(WaitServing(*client_a), "SERVING");
  RunResult a, b;
  std::thread thread_a([&] { StreamAndScore(*client_a, tracker_->address(), first, &a); });
  std::thread thread_b([&] { StreamAndScore(*client_b, tracker_->address(), second, &b); });
  thread_a.join();
  thread_b.join();
  EXPECT_NE(a.session_id, b.session_id);
  EXPECT_EQ(a.poses, static_cast<size_t>(kFrames));
  EXPECT_EQ(b.poses, static_cast<size_t>(kFrames));
  // Each trajectory fits its own ground truth (a mixed-up session would not).
  EXPECT_LT(a.ate_m, 0.02);
  EXPECT_LT(b.ate_m, 0.02);
  ASSERT_TRUE(a.mesh.has_value() && b.mesh.has_value());
  // Each mesh fits its own room. Alone, the same 40 frames give 2.6 mm / 3.3 cm / 88 % (seed 1) and
  // 2.6 mm / 5.6 cm / 65 % (seed 2: its first frames see less texture); concurrency changes nothing (the
  // figures are the same to the digit), so the bounds are the single runs' with a margin.
  EXPECT_LT(a.mesh->accuracy_cm, 6.0);
  EXPECT_LT(b.mesh->accuracy_cm, 8.0);
  EXPECT_GT(a.mesh->precision_pct, 70.0);
  EXPECT_GT(b.mesh->precision_pct, 55.0);
}

TEST_F(ServicesTest, BadRequestsGetStatusCodesAndTheServicesKeepRunning) {
  StartServices(/*with_mapper=*/true, {"--max-sessions", "2"});
  auto client = Client();
  ASSERT_EQ(WaitServing(*client), "SERVING");
  const CameraCalibration calibration = SmallCalibration();

  // No token, wrong token.
  EXPECT_EQ(Client("")->CreateSession(calibration).status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(Client("wrong")->CreateSession(calibration).status().code(), absl::StatusCode::kUnauthenticated);
  // NaN intrinsics, unknown session.
  CameraCalibration nan = calibration;
  nan.intrinsics.fx = std::nan("");
  EXPECT_EQ(client->CreateSession(nan).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(client->GetTrajectory("no-such-session", false).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(client->CloseSession("no-such-session").code(), absl::StatusCode::kNotFound);

  // Session limit.
  auto one = client->CreateSession(calibration);
  auto two = client->CreateSession(calibration);
  ASSERT_TRUE(one.ok() && two.ok());
  EXPECT_EQ(client->CreateSession(calibration).status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_TRUE(client->CloseSession(two->session_id).ok());

  // Malformed frames on a stream: each is answered with an error and the stream goes on.
  grpc::ClientContext context;
  context.AddMetadata("authorization", std::string("Bearer ") + kToken);
  auto stub = v1::Slam::NewStub(grpc::CreateChannel(tracker_->address(), grpc::InsecureChannelCredentials()));
  auto stream = stub->StreamFrames(&context);
  auto send = [&](int64_t index, v1::EncodedImage image) {
    v1::FrameRequest request;
    request.set_session_id(one->session_id);
    request.mutable_frame()->set_index(index);
    request.mutable_frame()->set_timestamp_ns(1000000 * (index + 1));
    *request.mutable_frame()->mutable_image() = std::move(image);
    return stream->Write(request);
  };
  v1::EncodedImage corrupt;
  corrupt.set_format(v1::IMAGE_FORMAT_JPEG);
  corrupt.set_width(320);
  corrupt.set_height(240);
  corrupt.set_data("this is not a JPEG file");
  ASSERT_TRUE(send(0, corrupt));
  RgbImage small(160, 120);
  auto wrong_size = wire::ToProto(small);
  ASSERT_TRUE(wrong_size.ok());
  ASSERT_TRUE(send(1, *wrong_size));
  RgbImage good(320, 240);
  for (int y = 0; y < 240; ++y)
    for (int x = 0; x < 320; ++x)
      for (int c = 0; c < 3; ++c) good.at(x, y)[c] = static_cast<uint8_t>((x * 7 + y * 13 + c * 50) % 256);
  auto good_frame = wire::ToProto(good);
  ASSERT_TRUE(good_frame.ok());
  ASSERT_TRUE(send(2, *good_frame));
  v1::FrameResponse response;
  ASSERT_TRUE(stream->Read(&response));
  EXPECT_EQ(response.frame_index(), 0);
  EXPECT_NE(response.error(), "");
  ASSERT_TRUE(stream->Read(&response));
  EXPECT_EQ(response.frame_index(), 1);
  EXPECT_NE(response.error().find("160x120"), std::string::npos) << response.error();
  ASSERT_TRUE(stream->Read(&response));
  EXPECT_EQ(response.frame_index(), 2);
  EXPECT_EQ(response.error(), "");
  EXPECT_EQ(response.state(), v1::TRACKING_STATE_INITIALIZING);
  // An oversized message (above the 64 MiB limit) ends the stream with RESOURCE_EXHAUSTED.
  v1::EncodedImage huge;
  huge.set_format(v1::IMAGE_FORMAT_RAW_RGB8);
  huge.set_width(320);
  huge.set_height(240);
  huge.set_data(std::string(65u << 20, 'x'));
  send(3, huge);
  while (stream->Read(&response)) {
  }
  EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);

  // The session and both services are still there.
  EXPECT_TRUE(client->GetTrajectory(one->session_id, false).ok());
  EXPECT_EQ(client->Health().value_or(""), "SERVING");
  EXPECT_TRUE(mapper_->running());
  // The mapper refuses callers without its token too.
  auto mapper_stub =
      v1::Mapper::NewStub(grpc::CreateChannel(mapper_->address(), grpc::InsecureChannelCredentials()));
  grpc::ClientContext mapper_context;
  v1::MapVersionRequest query;
  query.set_session_id(one->session_id);
  v1::MapVersionResponse version;
  EXPECT_EQ(mapper_stub->GetMapVersion(&mapper_context, query, &version).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  auto backend_stub =
      v1::Backend::NewStub(grpc::CreateChannel(backend_->address(), grpc::InsecureChannelCredentials()));
  grpc::ClientContext backend_context;
  v1::ProcessRequest process;
  process.set_session_id(one->session_id);
  v1::ProcessResponse processed;
  EXPECT_EQ(backend_stub->Process(&backend_context, process, &processed).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(backend_->running());
  const absl::Status closed = client->CloseSession(one->session_id);
  EXPECT_TRUE(closed.ok()) << closed;
}

TEST_F(ServicesTest, IdleSessionsAreClosedAndSigtermDrains) {
  StartServices(/*with_mapper=*/false, {"--idle-timeout-seconds", "1"});
  auto client = Client();
  ASSERT_EQ(WaitServing(*client), "SERVING");
  const CameraCalibration calibration = SmallCalibration();
  auto session = client->CreateSession(calibration);
  ASSERT_TRUE(session.ok()) << session.status();
  EXPECT_TRUE(client->GetTrajectory(session->session_id, false).ok());
  // Without a mapper there is no mesh.
  EXPECT_EQ(client->GetMesh(session->session_id).status().code(), absl::StatusCode::kFailedPrecondition);
  std::this_thread::sleep_for(std::chrono::milliseconds(2500));
  EXPECT_EQ(client->GetTrajectory(session->session_id, false).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(tracker_->Terminate(), 0);
}

}  // namespace
}  // namespace hislam
