// Opens a dataset by format name, or detects the format from the files present.
#pragma once

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "common/datasets/dataset_reader.h"

namespace hislam {

// Format names accepted by CreateDatasetReader (lower case; matching ignores case).
inline constexpr const char* kDatasetFormats[] = {"auto", "tum", "replica", "scannet", "folder", "video"};

// The format of `path` from its layout, first match wins:
//   a file -> "video"; a folder with rgb.txt -> "tum"; with a results/ folder -> "replica";
//   with a color/ folder -> "scannet"; with images in it or in image/ or rgb/ -> "folder".
// NotFound when the path does not exist, InvalidArgument when no layout matches.
absl::StatusOr<std::string> DetectDatasetFormat(const std::string& path);

// Opens `path` as `format` (one of kDatasetFormats). "video" is UnimplementedError when the library was
// built without OpenCV. Options are validated first.
absl::StatusOr<std::unique_ptr<DatasetReader>> CreateDatasetReader(const std::string& format,
                                                                   const std::string& path,
                                                                   const DatasetOptions& options);

}  // namespace hislam
