// A scratch folder unique to the running test and process. ctest runs every TEST() of a binary as its own
// process, in parallel, so fixed names under /tmp would let tests overwrite each other's files. The folders
// are removed when the test process exits, unless a test failed (its files help to find out why) or
// HISLAM_KEEP_TEST_FILES is set.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <set>
#include <string>

namespace hislam::testing {

namespace internal {

// Folders handed out in this process, removed by the destructor at exit. Constructed on first use, after
// gtest's UnitTest singleton (ScratchDir asks for it first), so it is destroyed before it.
class ScratchRegistry {
 public:
  static ScratchRegistry& Get() {
    static ScratchRegistry registry;
    return registry;
  }
  void Add(const std::filesystem::path& dir) {
    std::lock_guard<std::mutex> lock(mutex_);
    dirs_.insert(dir);
  }
  ~ScratchRegistry() {
    if (std::getenv("HISLAM_KEEP_TEST_FILES") != nullptr || ::testing::UnitTest::GetInstance()->Failed())
      return;
    for (const std::filesystem::path& dir : dirs_) {
      std::error_code ignored;
      std::filesystem::remove_all(dir, ignored);
    }
  }

 private:
  std::mutex mutex_;
  std::set<std::filesystem::path> dirs_;
};

}  // namespace internal

// <gtest TempDir>/<component>_<pid>_<suite>_<test>, created if missing.
inline std::filesystem::path ScratchDir(const std::string& component) {
  std::string name = component + "_" + std::to_string(::getpid());
  if (const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info()) {
    name += std::string("_") + info->test_suite_name() + "_" + info->name();
  }
  for (char& c : name) {
    if (c == '/' || c == '<' || c == '>' || c == ' ' || c == ',' || c == ':') c = '_';
  }
  const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) / name;
  std::filesystem::create_directories(dir);
  internal::ScratchRegistry::Get().Add(dir);
  return dir;
}

}  // namespace hislam::testing
