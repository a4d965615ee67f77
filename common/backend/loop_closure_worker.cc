#include "common/backend/loop_closure_worker.h"

#include <utility>

namespace hislam {

LoopClosureWorker::LoopClosureWorker(std::unique_ptr<LoopClosure> closure)
    : closure_(std::move(closure)), thread_([this] { Run(); }) {}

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
  return working_ || pending_.has_value();
}

absl::Status LoopClosureWorker::Submit(FrontendSnapshot snapshot, bool final) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (working_ || pending_.has_value()) {
      return absl::UnavailableError("LoopClosureWorker: busy with an earlier snapshot");
    }
    pending_ = std::move(snapshot);
    pending_final_ = final;
  }
  wake_.notify_all();
  return absl::OkStatus();
}

std::vector<absl::StatusOr<LoopClosureOutput>> LoopClosureWorker::TakeOutputs() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<absl::StatusOr<LoopClosureOutput>> outputs;
  outputs.swap(outputs_);
  return outputs;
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
    const bool final = pending_final_;
    pending_.reset();
    working_ = true;
    lock.unlock();
    absl::StatusOr<LoopClosureOutput> output = closure_->Process(snapshot, final);
    lock.lock();
    outputs_.push_back(std::move(output));
    working_ = false;
    idle_.notify_all();
    if (stop_) return;
  }
}

}  // namespace hislam
