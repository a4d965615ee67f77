#include "common/core/allocator.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <string>

namespace hislam {
namespace {

constexpr char kVariable[] = "PYTORCH_CUDA_ALLOC_CONF";

// Restores PYTORCH_CUDA_ALLOC_CONF as it was, so the tests leave the process environment unchanged.
class SavedVariable {
 public:
  SavedVariable() {
    const char* value = std::getenv(kVariable);
    had_value_ = value != nullptr;
    if (had_value_) value_ = value;
  }
  ~SavedVariable() {
    if (had_value_) {
      setenv(kVariable, value_.c_str(), 1);
    } else {
      unsetenv(kVariable);
    }
  }

 private:
  bool had_value_ = false;
  std::string value_;
};

TEST(ChooseCudaAllocatorSettingsTest, DefaultsToExpandableSegmentsWhenUnset) {
  EXPECT_EQ(ChooseCudaAllocatorSettings(nullptr), "expandable_segments:True");
}

TEST(ChooseCudaAllocatorSettingsTest, KeepsTheUsersValueEvenWhenEmpty) {
  EXPECT_EQ(ChooseCudaAllocatorSettings("max_split_size_mb:64"), "max_split_size_mb:64");
  EXPECT_EQ(ChooseCudaAllocatorSettings(""), "");
}

TEST(ApplyCudaAllocatorDefaultsTest, LeavesASetValueAlone) {
  SavedVariable saved;
  setenv(kVariable, "max_split_size_mb:64", 1);
  EXPECT_EQ(ApplyCudaAllocatorDefaults(), "max_split_size_mb:64");
  EXPECT_STREQ(std::getenv(kVariable), "max_split_size_mb:64");
  setenv(kVariable, "", 1);
  EXPECT_EQ(ApplyCudaAllocatorDefaults(), "");
  EXPECT_STREQ(std::getenv(kVariable), "");
}

TEST(ApplyCudaAllocatorDefaultsTest, SetsTheDefaultOnlyInCudaBuildsWhenUnset) {
  SavedVariable saved;
  unsetenv(kVariable);
  const std::string in_effect = ApplyCudaAllocatorDefaults();
  const char* value = std::getenv(kVariable);
#ifdef HISLAM_WITH_CUDA
  EXPECT_EQ(in_effect, kDefaultCudaAllocatorSettings);
  ASSERT_NE(value, nullptr);
  EXPECT_STREQ(value, kDefaultCudaAllocatorSettings);
#else
  EXPECT_EQ(in_effect, "");
  EXPECT_EQ(value, nullptr);
#endif
}

}  // namespace
}  // namespace hislam
