#include "common/datasets/dataset_factory.h"

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/core/status_macros.h"
#include "common/datasets/dataset_files.h"
#include "common/datasets/folder_reader.h"
#include "common/datasets/replica_reader.h"
#include "common/datasets/scannet_reader.h"
#include "common/datasets/tum_reader.h"
#ifdef HISLAM_HAVE_OPENCV
#include "common/datasets/video_reader.h"
#endif

namespace hislam {

absl::StatusOr<std::string> DetectDatasetFormat(const std::string& path) {
  if (IsRegularFile(path) || absl::StartsWith(path, "camera:")) return std::string("video");
  RETURN_IF_ERROR(RequireDirectory(path, "dataset"));
  if (IsRegularFile(JoinPath(path, "rgb.txt"))) return std::string("tum");
  if (IsDirectory(JoinPath(path, "results"))) return std::string("replica");
  if (IsDirectory(JoinPath(path, "color"))) return std::string("scannet");
  if (FindImageFolder(path).ok()) return std::string("folder");
  return absl::InvalidArgumentError(absl::StrCat(
      path,
      ": cannot tell the dataset format: expected rgb.txt (TUM RGB-D), results/ (Replica), color/ (ScanNet) "
      "or .png/.jpg images in the folder or its image/ or rgb/ subfolder"));
}

absl::StatusOr<std::unique_ptr<DatasetReader>> CreateDatasetReader(const std::string& format,
                                                                   const std::string& path,
                                                                   const DatasetOptions& options) {
  RETURN_IF_ERROR(options.Validate());
  std::string name = absl::AsciiStrToLower(format);
  if (name == "auto") {
    ASSIGN_OR_RETURN(name, DetectDatasetFormat(path));
  }
  if (name == "tum") return OpenTumDataset(path, options);
  if (name == "replica") return OpenReplicaDataset(path, options);
  if (name == "scannet") return OpenScanNetDataset(path, options);
  if (name == "folder") return OpenImageFolderDataset(path, options);
  if (name == "video") {
#ifdef HISLAM_HAVE_OPENCV
    return OpenVideoDataset(path, options);
#else
    return absl::UnimplementedError(
        absl::StrCat(path,
                     ": cannot read video files: hislam_datasets was built without OpenCV "
                     "(configure with OpenCV 4 installed and HISLAM_WITH_OPENCV=ON)"));
#endif
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown dataset format '", format, "'; expected one of ",
                                                 absl::StrJoin(kDatasetFormats, ", ")));
}

}  // namespace hislam
