// Applying a GlobalUpdate (global_update.h) to the frontend's keyframe buffer: poses replaced, inverse
// depths divided by the depth scale and their variances by its square (Var(d / s) = Var(d) / s^2).
#pragma once

#include "absl/status/status.h"
#include "common/backend/global_update.h"
#include "common/tracking/keyframe_buffer.h"

namespace hislam {

// All or nothing: NotFound (naming the id) when a correction names a keyframe the buffer does not hold (it
// may have been removed since the snapshot) and InvalidArgument for a non-positive scale; the buffer is
// unchanged then. The caller checks previous_version against its own state.
absl::Status ApplyGlobalUpdate(const GlobalUpdate& update, KeyframeBuffer* buffer);

}  // namespace hislam
