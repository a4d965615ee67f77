// Helpers for propagating absl::Status through functions that return Status or StatusOr<T>.
#pragma once

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define HISLAM_STATUS_CONCAT_INNER_(a, b) a##b
#define HISLAM_STATUS_CONCAT_(a, b) HISLAM_STATUS_CONCAT_INNER_(a, b)

// Returns from the current function if `expr` (an absl::Status) is not OK.
#define RETURN_IF_ERROR(expr)                               \
  do {                                                      \
    ::absl::Status hislam_status_ = (expr);                 \
    if (!hislam_status_.ok()) return hislam_status_;        \
  } while (false)

// `ASSIGN_OR_RETURN(auto x, Foo());` declares/assigns `x` from a StatusOr or returns its error.
#define ASSIGN_OR_RETURN(lhs, expr) \
  HISLAM_ASSIGN_OR_RETURN_IMPL_(HISLAM_STATUS_CONCAT_(hislam_statusor_, __LINE__), lhs, expr)

#define HISLAM_ASSIGN_OR_RETURN_IMPL_(statusor, lhs, expr) \
  auto statusor = (expr);                                  \
  if (!statusor.ok()) return statusor.status();            \
  lhs = std::move(statusor).value()
