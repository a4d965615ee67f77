#include "services/tracker/mapper_feeder.h"

#include <chrono>

#include "absl/strings/str_cat.h"
#include "proto/wire/convert.h"
#include "proto/wire/packed_array.h"
#include "services/common/service_support.h"

namespace hislam::services {
namespace {

bool IsTransportError(const grpc::Status& status) {
  return status.error_code() == grpc::StatusCode::UNAVAILABLE ||
         status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED;
}

v1::UpdateKind ToProto(MapUpdate::Kind kind) {
  switch (kind) {
    case MapUpdate::Kind::kKeyframes:
      return v1::UPDATE_KIND_KEYFRAMES;
    case MapUpdate::Kind::kGlobalUpdate:
      return v1::UPDATE_KIND_GLOBAL_UPDATE;
    case MapUpdate::Kind::kFinal:
      return v1::UPDATE_KIND_FINAL;
  }
  return v1::UPDATE_KIND_UNSPECIFIED;
}

}  // namespace

MapperFeeder::MapperFeeder(std::shared_ptr<v1::Mapper::Stub> stub, std::string session_id, std::string token,
                           MapperFeederOptions options)
    : stub_(std::move(stub)),
      session_id_(std::move(session_id)),
      token_(std::move(token)),
      options_(options),
      thread_([this] { Run(); }) {}

MapperFeeder::~MapperFeeder() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
    queue_.clear();
    if (in_flight_ != nullptr) in_flight_->TryCancel();
  }
  wake_.notify_all();
  thread_.join();
}

void MapperFeeder::Push(std::vector<MapUpdate> updates) {
  if (updates.empty()) return;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (MapUpdate& update : updates) {
      // Every update carries all current keyframes: a newer one replaces a queued one; a merged update is a
      // global one if either was (the map must treat the poses as moved).
      if (!queue_.empty() && queue_.back().kind != MapUpdate::Kind::kFinal) {
        if (queue_.back().kind == MapUpdate::Kind::kGlobalUpdate &&
            update.kind == MapUpdate::Kind::kKeyframes) {
          update.kind = MapUpdate::Kind::kGlobalUpdate;
        }
        queue_.back() = std::move(update);
      } else {
        queue_.push_back(std::move(update));
      }
    }
  }
  wake_.notify_all();
}

absl::Status MapperFeeder::Flush(double timeout_seconds) {
  std::unique_lock<std::mutex> lock(mutex_);
  const bool done =
      idle_.wait_for(lock, std::chrono::milliseconds(static_cast<int64_t>(timeout_seconds * 1e3)),
                     [&] { return queue_.empty() && !sending_; });
  if (!done) return absl::DeadlineExceededError("the mapper did not take the updates in time");
  return last_status_;
}

int64_t MapperFeeder::map_version() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return map_version_;
}

int64_t MapperFeeder::failures() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return failures_;
}

void MapperFeeder::Run() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (true) {
    wake_.wait(lock, [&] { return stop_ || !queue_.empty(); });
    if (stop_) return;
    MapUpdate update = std::move(queue_.front());
    queue_.pop_front();
    sending_ = true;
    lock.unlock();
    const absl::Status status = Send(update);
    lock.lock();
    sending_ = false;
    last_status_ = status;
    if (!status.ok()) {
      ++failures_;
      LogEvent("hislam_tracker", "mapper_update_failed",
               {{"session", session_id_}, {"error", status.ToString()}});
    }
    if (queue_.empty()) idle_.notify_all();
  }
}

grpc::Status MapperFeeder::Call(const v1::UpdateKeyframesRequest& request,
                                v1::UpdateKeyframesResponse* response) {
  grpc::ClientContext context;
  AddToken(&context, token_);
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::milliseconds(static_cast<int64_t>(options_.deadline_seconds * 1000)));
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_) return grpc::Status(grpc::StatusCode::CANCELLED, "stopping");
    in_flight_ = &context;
  }
  grpc::Status status = stub_->UpdateKeyframes(&context, request, response);
  std::lock_guard<std::mutex> lock(mutex_);
  in_flight_ = nullptr;
  return status;
}

namespace {

// The full wire form of a keyframe, encoded on first use (images and priors make this the costly part).
absl::StatusOr<v1::KeyframeState*> EncodedOnce(const KeyframeState& state,
                                               std::map<int64_t, v1::KeyframeState>* encoded) {
  auto it = encoded->find(state.id);
  if (it == encoded->end()) {
    absl::StatusOr<v1::KeyframeState> proto = wire::ToProto(state);
    if (!proto.ok()) return proto.status();
    it = encoded->emplace(state.id, *std::move(proto)).first;
  }
  return &it->second;
}

}  // namespace

absl::StatusOr<v1::UpdateKeyframesRequest> MapperFeeder::BuildRequest(
    const MapUpdate& update, std::map<int64_t, v1::KeyframeState>* encoded) {
  v1::UpdateKeyframesRequest request;
  request.set_session_id(session_id_);
  request.set_kind(ToProto(update.kind));
  for (const KeyframeState& state : update.states) {
    if (sent_in_full_.count(state.id) > 0) {
      v1::KeyframeGeometry* geometry = request.add_known_keyframes();
      geometry->set_id(state.id);
      *geometry->mutable_world_from_camera() = wire::ToProto(state.world_from_camera);
      geometry->set_inverse_depth(wire::PackLittleEndian(state.inverse_depth));
      geometry->set_depth_variance(wire::PackLittleEndian(state.depth_variance));
      for (const float value : state.prior_alignment) geometry->add_prior_alignment(value);
    } else {
      absl::StatusOr<v1::KeyframeState*> proto = EncodedOnce(state, encoded);
      if (!proto.ok()) return proto.status();
      *request.add_new_keyframes() = std::move(**proto);  // used up: a rebuild starts a fresh cache
    }
  }
  return request;
}

absl::Status MapperFeeder::Send(const MapUpdate& update, bool may_rebuild) {
  std::map<int64_t, v1::KeyframeState> encoded;
  // Ahead of the update: new keyframes beyond one message's share go in staging requests.
  for (bool again = true; again;) {
    again = false;
    size_t pending_bytes = 0;
    for (const KeyframeState& state : update.states) {
      if (sent_in_full_.count(state.id) > 0) continue;
      absl::StatusOr<v1::KeyframeState*> proto = EncodedOnce(state, &encoded);
      if (!proto.ok()) return proto.status();
      pending_bytes += (*proto)->ByteSizeLong();
    }
    if (pending_bytes <= options_.max_new_keyframe_bytes) break;  // the update itself carries them
    v1::UpdateKeyframesRequest staging;
    staging.set_session_id(session_id_);
    staging.set_staging(true);
    staging.set_kind(v1::UPDATE_KIND_KEYFRAMES);
    size_t bytes = 0;
    for (const KeyframeState& state : update.states) {
      if (sent_in_full_.count(state.id) > 0) continue;
      auto it = encoded.find(state.id);
      const size_t size = it->second.ByteSizeLong();
      if (bytes + size <= options_.max_new_keyframe_bytes || staging.new_keyframes().empty()) {
        bytes += size;
        // Moved, not copied: a large backlog is held once. A staged keyframe is needed again only as
        // geometry, or in full after a rebuild, which encodes afresh.
        *staging.add_new_keyframes() = std::move(it->second);
        encoded.erase(it);
      }
    }
    for (int attempt = 0; attempt < options_.transport_attempts; ++attempt) {
      staging.set_update_index(next_update_index_);
      v1::UpdateKeyframesResponse response;
      const grpc::Status status = Call(staging, &response);
      if (status.ok()) {
        next_update_index_ = response.next_update_index();
        if (!response.applied()) continue;  // an index we had lost track of: again with the mapper's
        for (const v1::KeyframeState& sent : staging.new_keyframes()) sent_in_full_.insert(sent.id());
        again = true;
        break;
      }
      if (!IsTransportError(status)) return FromGrpcStatus(status);
      std::this_thread::sleep_for(std::chrono::milliseconds(500 << attempt));
    }
    if (!again) return absl::UnavailableError("mapper: staging keyframes failed");
  }

  absl::StatusOr<v1::UpdateKeyframesRequest> request = BuildRequest(update, &encoded);
  if (!request.ok()) return request.status();
  // A transport error after the mapper applied the request loses only the answer: the retry under the same
  // index is then answered "applied before" with the next index, and that is our own update.
  bool maybe_applied = false;
  grpc::Status status;
  for (int attempt = 0; attempt < options_.transport_attempts + 2; ++attempt) {
    const int64_t index = next_update_index_;
    request->set_update_index(index);
    v1::UpdateKeyframesResponse response;
    status = Call(*request, &response);
    if (status.ok()) {
      next_update_index_ = response.next_update_index();
      const bool ours_before =
          !response.applied() && maybe_applied && response.next_update_index() == index + 1;
      // Applied before under this index by someone else's request: send ours under the next one.
      if (!response.applied() && !ours_before) {
        maybe_applied = false;
        continue;
      }
      // Only current keyframes matter from now on: dropped ones never come back.
      std::set<int64_t> sent;
      for (const v1::KeyframeState& state : request->new_keyframes()) sent.insert(state.id());
      for (const v1::KeyframeGeometry& geometry : request->known_keyframes()) sent.insert(geometry.id());
      sent_in_full_ = std::move(sent);
      std::lock_guard<std::mutex> lock(mutex_);
      map_version_ = response.map_version();
      return absl::OkStatus();
    }
    if (status.error_code() == grpc::StatusCode::FAILED_PRECONDITION && may_rebuild) {
      // The mapper lacks a keyframe we thought it had: everything again in full, staged like any backlog
      // so that a large map does not exceed one message.
      sent_in_full_.clear();
      return Send(update, /*may_rebuild=*/false);
    }
    if (!IsTransportError(status)) break;
    maybe_applied = true;
    std::this_thread::sleep_for(std::chrono::milliseconds(500 << std::min(attempt, 3)));
  }
  if (status.ok()) return absl::AbortedError("mapper: every index sent was reported as applied before");
  return absl::Status(FromGrpcStatus(status).code(),
                      absl::StrCat("mapper update ", next_update_index_, ": ", status.error_message()));
}

}  // namespace hislam::services
