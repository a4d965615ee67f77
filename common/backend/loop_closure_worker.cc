#include "common/backend/loop_closure_worker.h"

#include <c10/core/StreamGuard.h>
#include <c10/core/impl/VirtualGuardImpl.h>

#include <chrono>
#include <utility>

#include "absl/strings/str_cat.h"

namespace hislam {

LoopClosureWorker::LoopClosureWorker(std::unique_ptr<LoopClosure> closure,
                                     const LoopClosureWorkerOptions& options)
    : closure_(std::move(closure)), options_(options), thread_([this] { Run(); }) {}

LoopClosureWorker::~LoopClosureWorker() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  wake_.notify_all();
  thread_.join();
}

bool LoopClosureWorker::busy() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return outstanding_;
}

namespace {

// An event recorded on the calling thread's current stream of `stream`'s device, when that is not `stream`
// (see LoopClosureWorkerOptions::stream); none off CUDA.
std::optional<c10::Event> RecordIfOtherStream(const std::optional<c10::Stream>& stream) {
  if (!stream.has_value() || stream->device_type() != c10::DeviceType::CUDA) return std::nullopt;
  const c10::impl::VirtualGuardImpl cuda(c10::DeviceType::CUDA);
  const c10::Stream current = cuda.getStream(stream->device());
  if (current == *stream) return std::nullopt;
  std::optional<c10::Event> event(std::in_place, c10::DeviceType::CUDA);
  event->record(current);
  return event;
}

void RecordStreamIfCuda(const torch::Tensor& tensor, const c10::Stream& stream) {
  if (tensor.defined() && tensor.is_cuda()) tensor.record_stream(stream);
}

// Marks every device tensor of the snapshot as used on `stream` (the features are shared with the frontend).
void RecordSnapshotStream(const FrontendSnapshot& snapshot, const c10::Stream& stream) {
  RecordStreamIfCuda(snapshot.camera_from_world, stream);
  RecordStreamIfCuda(snapshot.inverse_depths, stream);
  RecordStreamIfCuda(snapshot.intrinsics8, stream);
  RecordStreamIfCuda(snapshot.edge_targets, stream);
  RecordStreamIfCuda(snapshot.edge_weights, stream);
  for (const FrameFeatures& features : snapshot.features) {
    for (const torch::Tensor& level : features.descriptor_pyramid) RecordStreamIfCuda(level, stream);
    for (const torch::Tensor& level : features.image_pyramid) RecordStreamIfCuda(level, stream);
    RecordStreamIfCuda(features.context, stream);
  }
}

}  // namespace

absl::Status LoopClosureWorker::Submit(FrontendSnapshot snapshot, bool final) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (outstanding_) return absl::UnavailableError("LoopClosureWorker: busy with an earlier snapshot");
    try {
      pending_ready_ = RecordIfOtherStream(options_.stream);
    } catch (const c10::Error& e) {
      return absl::InternalError(
          absl::StrCat("LoopClosureWorker: cannot order the snapshot: ", e.what_without_backtrace()));
    }
    pending_ = std::move(snapshot);
    pending_final_ = final;
    outstanding_ = true;
    keyframes_since_submit_ = 0;
  }
  wake_.notify_all();
  return absl::OkStatus();
}

std::vector<absl::StatusOr<LoopClosureOutput>> LoopClosureWorker::TakeOutputs() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<absl::StatusOr<LoopClosureOutput>> outputs;
  outputs.swap(outputs_);
  if (!outputs.empty()) outstanding_ = false;
  return outputs;
}

std::vector<absl::StatusOr<LoopClosureOutput>> LoopClosureWorker::OnKeyframe() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!outstanding_) return {};
    ++keyframes_since_submit_;
    if (options_.apply_after_keyframes >= 0 && keyframes_since_submit_ < options_.apply_after_keyframes) {
      return {};
    }
  }
  if (options_.apply_after_keyframes >= 0) {
    const auto start = std::chrono::steady_clock::now();
    WaitIdle();
    const std::chrono::duration<double> waited = std::chrono::steady_clock::now() - start;
    std::lock_guard<std::mutex> lock(mutex_);
    waited_seconds_ += waited.count();
  }
  return TakeOutputs();
}

std::vector<absl::StatusOr<LoopClosureOutput>> LoopClosureWorker::OnFrame() {
  if (options_.apply_after_keyframes >= 0) return {};
  return TakeOutputs();
}

double LoopClosureWorker::waited_seconds() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return waited_seconds_;
}

void LoopClosureWorker::WaitIdle() {
  std::unique_lock<std::mutex> lock(mutex_);
  idle_.wait(lock, [this] { return !working_ && !pending_.has_value(); });
}

void LoopClosureWorker::Run() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    wake_.wait(lock, [this] { return stop_ || pending_.has_value(); });
    if (!pending_.has_value()) return;  // stopping with nothing left
    FrontendSnapshot snapshot = std::move(*pending_);
    std::optional<c10::Event> ready = std::move(pending_ready_);
    const bool final = pending_final_;
    pending_.reset();
    pending_ready_.reset();
    working_ = true;
    lock.unlock();
    absl::StatusOr<LoopClosureOutput> output = [&]() -> absl::StatusOr<LoopClosureOutput> {
      std::optional<c10::StreamGuard> guard;
      if (options_.stream.has_value()) guard.emplace(*options_.stream);
      if (ready.has_value()) {
        try {
          ready->block(*options_.stream);
          RecordSnapshotStream(snapshot, *options_.stream);
        } catch (const c10::Error& e) {
          return absl::InternalError(
              absl::StrCat("LoopClosureWorker: cannot order the snapshot: ", e.what_without_backtrace()));
        }
      }
      return closure_->Process(snapshot, final);
    }();
    lock.lock();
    outputs_.push_back(std::move(output));
    working_ = false;
    idle_.notify_all();
    if (stop_) return;
  }
}

namespace {

absl::Status HandleAll(const std::vector<absl::StatusOr<LoopClosureOutput>>& outputs,
                       const LoopOutputHandler& handle) {
  for (const auto& output : outputs) {
    if (absl::Status s = handle(output); !s.ok()) return s;
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status LoopClosureAfterKeyframe(const Frontend& frontend, LoopClosureWorker* worker,
                                      const LoopOutputHandler& handle) {
  if (absl::Status s = HandleAll(worker->OnKeyframe(), handle); !s.ok()) return s;
  if (frontend.state() != TrackingState::kTracking || worker->busy()) return absl::OkStatus();
  absl::StatusOr<FrontendSnapshot> snapshot = frontend.Snapshot(worker->wants_edges());
  if (!snapshot.ok()) return snapshot.status();
  return worker->Submit(*std::move(snapshot));
}

absl::Status FinishLoopClosure(const Frontend& frontend, LoopClosureWorker* worker,
                               const LoopOutputHandler& handle) {
  worker->WaitIdle();
  if (absl::Status s = HandleAll(worker->TakeOutputs(), handle); !s.ok()) return s;
  if (frontend.state() != TrackingState::kTracking) return absl::OkStatus();
  for (int pass = 0; pass < 2; ++pass) {  // the last keyframes' search, then the PGBA it made due
    if (pass == 1 && !worker->wants_edges()) break;
    absl::StatusOr<FrontendSnapshot> snapshot = frontend.Snapshot(worker->wants_edges());
    if (!snapshot.ok()) return snapshot.status();
    if (absl::Status s = worker->Submit(*std::move(snapshot), /*final=*/true); !s.ok()) return s;
    worker->WaitIdle();
    if (absl::Status s = HandleAll(worker->TakeOutputs(), handle); !s.ok()) return s;
  }
  return absl::OkStatus();
}

}  // namespace hislam
