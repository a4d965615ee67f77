// Sends a tracker session's map updates (TrackerSession::TakeMapUpdates) to the mapper service from its own
// thread, so that tracking never waits for the map. Updates still queued are merged into the newest (each
// carries all current keyframes; the merge is a global update if any of them was); the final update is
// never merged away. A keyframe's image goes once: after the mapper acknowledged it, later updates carry its
// geometry only, and a backlog of new keyframes too large for one message goes ahead in staging requests.
// Transport failures are retried with the same request (the mapper recognises an update it has applied by
// its index); an update that still fails is logged, and the next one carries its keyframes again. Tracking
// goes on regardless.
#pragma once

#include <grpcpp/grpcpp.h>

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>

#include "absl/status/status.h"
#include "common/pipeline/tracker_session.h"
#include "hislam/v1/mapper_service.grpc.pb.h"

namespace hislam::services {

struct MapperFeederOptions {
  double deadline_seconds = 300.0;  // per call (a final update runs the map's last iterations)
  // New keyframes per message at most this many bytes (a raw 512x384 keyframe with priors is about 3 MB);
  // well below the 64 MiB message limit. Default 24 MiB.
  size_t max_new_keyframe_bytes = 24u << 20;
  int transport_attempts = 3;  // tries of one request on UNAVAILABLE / DEADLINE_EXCEEDED
};

class MapperFeeder {
 public:
  MapperFeeder(std::shared_ptr<v1::Mapper::Stub> stub, std::string session_id, std::string token,
               MapperFeederOptions options);
  ~MapperFeeder();  // cancels the update in flight; queued updates are dropped

  void Push(std::vector<MapUpdate> updates);
  // Blocks until every pushed update was sent (or failed), at most timeout_seconds: the status of the last
  // update sent (DeadlineExceeded when the wait timed out).
  absl::Status Flush(double timeout_seconds);
  int64_t map_version() const;
  int64_t failures() const;

 private:
  void Run();
  // may_rebuild: after FAILED_PRECONDITION (the mapper lost keyframes), send everything in full once.
  absl::Status Send(const MapUpdate& update, bool may_rebuild = true);
  // One call with this feeder's token and deadline; the context is cancellable from the destructor.
  grpc::Status Call(const v1::UpdateKeyframesRequest& request, v1::UpdateKeyframesResponse* response);
  // Keyframes the mapper has in full go as geometry; the rest in full, taken from `encoded` (by id; the
  // staging pass's cache, filled where missing) and moved out of it into the request.
  absl::StatusOr<v1::UpdateKeyframesRequest> BuildRequest(const MapUpdate& update,
                                                          std::map<int64_t, v1::KeyframeState>* encoded);

  std::shared_ptr<v1::Mapper::Stub> stub_;
  const std::string session_id_, token_;
  const MapperFeederOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable wake_, idle_;
  std::deque<MapUpdate> queue_;
  bool sending_ = false, stop_ = false;
  grpc::ClientContext* in_flight_ = nullptr;  // guarded by mutex_
  absl::Status last_status_;
  int64_t map_version_ = 0, failures_ = 0;
  // Feeder thread only.
  int64_t next_update_index_ = 0;
  std::set<int64_t> sent_in_full_;
  std::thread thread_;
};

}  // namespace hislam::services
