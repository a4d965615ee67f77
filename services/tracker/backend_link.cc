#include "services/tracker/backend_link.h"

#include <chrono>

#include "services/common/backend_messages.h"
#include "services/common/service_support.h"

namespace hislam::services {

BackendLink::BackendLink(std::shared_ptr<v1::Backend::Stub> stub, std::string session_id, std::string token,
                         double deadline_seconds, int apply_after_keyframes, SnapshotFunction snapshot,
                         ApplyFunction apply)
    : stub_(std::move(stub)),
      session_id_(std::move(session_id)),
      token_(std::move(token)),
      deadline_seconds_(deadline_seconds),
      apply_after_keyframes_(apply_after_keyframes),
      snapshot_(std::move(snapshot)),
      apply_(std::move(apply)),
      thread_([this] { Run(); }) {}

BackendLink::~BackendLink() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
    if (in_flight_ != nullptr) in_flight_->TryCancel();
  }
  wake_.notify_all();
  thread_.join();
}

void BackendLink::OnKeyframe() {
  if (apply_after_keyframes_ < 0) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      pending_ = true;
    }
    wake_.notify_all();
    return;
  }
  std::optional<absl::StatusOr<BackendOutput>> due;
  bool with_edges;
  std::set<int64_t> known;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    if (outstanding_) {
      if (++keyframes_since_snapshot_ < apply_after_keyframes_) return;
      if (!idle_.wait_for(lock, std::chrono::milliseconds(static_cast<int64_t>(deadline_seconds_ * 1e3)),
                          [&] { return result_.has_value(); })) {
        lock.unlock();  // still outstanding: the next keyframe waits again
        CountFailure(absl::DeadlineExceededError("the backend's output was not back in time"),
                     "backend_output_late");
        return;
      }
      due = std::move(result_);
      result_.reset();
      outstanding_ = false;
    }
    with_edges = wants_edges_;
    known = known_;
  }
  if (due.has_value()) {
    const absl::Status status = due->ok() ? apply_(**due) : due->status();
    if (!status.ok()) CountFailure(status, "backend_pass_failed");
    std::lock_guard<std::mutex> lock(mutex_);  // Exchange updated them before the result was posted
    with_edges = wants_edges_;
    known = known_;
  }
  absl::StatusOr<BackendSnapshot> snapshot = snapshot_(with_edges, /*final=*/false, known);
  if (!snapshot.ok()) {
    CountFailure(snapshot.status(), "backend_pass_failed");
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    request_ = *std::move(snapshot);
    outstanding_ = true;
    keyframes_since_snapshot_ = 0;
  }
  wake_.notify_all();
}

int64_t BackendLink::failures() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return failures_;
}

void BackendLink::CountFailure(const absl::Status& status, const char* event) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_) return;
    ++failures_;
  }
  LogEvent("hislam_tracker", event, {{"session", session_id_}, {"error", status.ToString()}});
}

void BackendLink::Run() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    wake_.wait(lock, [&] { return stop_ || (!working_ && (pending_ || request_.has_value())); });
    if (stop_) return;
    working_ = true;
    if (request_.has_value()) {  // apply_after_keyframes >= 0: send; OnKeyframe applies the output
      BackendSnapshot snapshot = std::move(*request_);
      request_.reset();
      lock.unlock();
      absl::StatusOr<BackendOutput> output = Exchange(snapshot);
      lock.lock();
      result_ = std::move(output);
    } else {
      pending_ = false;
      lock.unlock();
      const absl::Status status = Pass(/*final=*/false);
      if (!status.ok()) CountFailure(status, "backend_pass_failed");
      lock.lock();
    }
    working_ = false;
    idle_.notify_all();
  }
}

absl::StatusOr<BackendOutput> BackendLink::Exchange(const BackendSnapshot& snapshot) {
  absl::StatusOr<v1::ProcessRequest> request = ToProto(snapshot, session_id_);
  if (!request.ok()) return request.status();
  grpc::ClientContext context;
  AddToken(&context, token_);
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::milliseconds(static_cast<int64_t>(deadline_seconds_ * 1e3)));
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_) return absl::CancelledError("stopping");
    in_flight_ = &context;
  }
  v1::ProcessResponse response;
  const grpc::Status status = stub_->Process(&context, *request, &response);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    in_flight_ = nullptr;
  }
  if (!status.ok()) return FromGrpcStatus(status);
  absl::StatusOr<BackendOutput> output = FromProto(response);
  if (!output.ok()) return output.status();
  std::lock_guard<std::mutex> lock(mutex_);
  known_ = std::set<int64_t>(response.known_ids().begin(), response.known_ids().end());
  wants_edges_ = output->wants_edges;
  return output;
}

absl::Status BackendLink::Pass(bool final) {
  std::set<int64_t> known;
  bool with_edges;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    known = known_;
    with_edges = wants_edges_;
  }
  absl::StatusOr<BackendSnapshot> snapshot = snapshot_(with_edges, final, known);
  if (!snapshot.ok()) return snapshot.status();
  absl::StatusOr<BackendOutput> output = Exchange(*snapshot);
  if (!output.ok()) return output.status();
  return apply_(*output);
}

absl::Status BackendLink::RunFinalPasses(double timeout_seconds) {
  {
    std::unique_lock<std::mutex> lock(mutex_);
    pending_ = false;  // the final pass searches every keyframe anyway
    if (!idle_.wait_for(lock, std::chrono::milliseconds(static_cast<int64_t>(timeout_seconds * 1e3)),
                        [&] { return !working_ && !request_.has_value(); })) {
      return absl::DeadlineExceededError("the backend pass in flight did not end in time");
    }
    working_ = true;  // keep the thread out while the final passes run here
    if (result_.has_value()) {  // the outstanding output first, as in-process (apply_after_keyframes >= 0)
      std::optional<absl::StatusOr<BackendOutput>> due = std::move(result_);
      result_.reset();
      outstanding_ = false;
      lock.unlock();
      const absl::Status status = (*due).ok() ? apply_(**due) : due->status();
      if (!status.ok()) CountFailure(status, "backend_pass_failed");
    }
  }
  absl::Status status = Pass(/*final=*/true);
  bool again;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    again = status.ok() && wants_edges_;
  }
  if (again) status = Pass(/*final=*/true);  // the PGBA the last search made due, with the edges
  std::lock_guard<std::mutex> lock(mutex_);
  working_ = false;
  idle_.notify_all();
  return status;
}

}  // namespace hislam::services
