// BackendSnapshot / BackendOutput (common/pipeline/backend_session.h) to and from the hislam.v1.Backend
// messages. The tracker encodes keyframe images losslessly (PNG): the backend's features must be the
// frontend's.
#pragma once

#include "absl/status/statusor.h"
#include "common/pipeline/backend_session.h"
#include "hislam/v1/backend_service.pb.h"

namespace hislam::services {

absl::StatusOr<v1::ProcessRequest> ToProto(const BackendSnapshot& snapshot, const std::string& session_id);
absl::StatusOr<BackendSnapshot> FromProto(const v1::ProcessRequest& request);
v1::ProcessResponse ToProto(const BackendOutput& output);
absl::StatusOr<BackendOutput> FromProto(const v1::ProcessResponse& response);

}  // namespace hislam::services
