// A scratch folder unique to the running test and process. ctest runs every TEST() of a binary as its own
// process, in parallel, so fixed names under /tmp would let tests overwrite each other's files.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

#include <gtest/gtest.h>

namespace hislam::testing {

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
  return dir;
}

}  // namespace hislam::testing
