#include "services/tracker/backend_link.h"

#include <chrono>

#include "services/common/backend_messages.h"
#include "services/common/service_support.h"

namespace hislam::services {

BackendLink::BackendLink(std::shared_ptr<v1::Backend::Stub> stub, std::string session_id, std::string token,
                         double deadline_seconds, SnapshotFunction snapshot, ApplyFunction apply)
    : stub_(std::move(stub)),
      session_id_(std::move(session_id)),
      token_(std::move(token)),
      deadline_seconds_(deadline_seconds),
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

void BackendLink::KeyframeAdded() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    pending_ = true;
  }
  wake_.notify_all();
}

int64_t BackendLink::failures() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return failures_;
}

void BackendLink::Run() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    wake_.wait(lock, [&] { return stop_ || (pending_ && !working_); });
    if (stop_) return;
    pending_ = false;
    working_ = true;
    lock.unlock();
    const absl::Status status = Pass(/*final=*/false);
    lock.lock();
    working_ = false;
    if (!status.ok() && !stop_) {
      ++failures_;
      LogEvent("hislam_tracker", "backend_pass_failed",
               {{"session", session_id_}, {"error", status.ToString()}});
    }
    idle_.notify_all();
  }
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
  absl::StatusOr<v1::ProcessRequest> request = ToProto(*snapshot, session_id_);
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
  {
    std::lock_guard<std::mutex> lock(mutex_);
    known_ = std::set<int64_t>(response.known_ids().begin(), response.known_ids().end());
    wants_edges_ = output->wants_edges;
  }
  return apply_(*output);
}

absl::Status BackendLink::RunFinalPasses(double timeout_seconds) {
  {
    std::unique_lock<std::mutex> lock(mutex_);
    pending_ = false;  // the final pass searches every keyframe anyway
    if (!idle_.wait_for(lock, std::chrono::milliseconds(static_cast<int64_t>(timeout_seconds * 1e3)),
                        [&] { return !working_; })) {
      return absl::DeadlineExceededError("the backend pass in flight did not end in time");
    }
    working_ = true;  // keep the thread out while the final passes run here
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
