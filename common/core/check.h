// CHECK-style invariants for programmer errors only (never for bad input, which gets an absl::Status).
#pragma once

#include <cstdio>
#include <cstdlib>

#define HISLAM_CHECK(condition)                                                                  \
  do {                                                                                           \
    if (!(condition)) {                                                                          \
      std::fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #condition);         \
      std::abort();                                                                              \
    }                                                                                            \
  } while (false)

#define HISLAM_CHECK_MSG(condition, message)                                                     \
  do {                                                                                           \
    if (!(condition)) {                                                                          \
      std::fprintf(stderr, "%s:%d: check failed: %s (%s)\n", __FILE__, __LINE__, #condition,     \
                   message);                                                                     \
      std::abort();                                                                              \
    }                                                                                            \
  } while (false)
