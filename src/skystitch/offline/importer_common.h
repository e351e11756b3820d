// What the importer's sources share (offline/importer.h): writing one source's files and the scene.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "skystitch/io/scene.h"
#include "skystitch/offline/importer.h"
#include "skystitch/sensor/calibration.h"
#include "skystitch/sensor/telemetry.h"

namespace skystitch::import_detail {

// A source's frames go to ID.mp4 as they come; its rows and calibration are written by finish().
class SourceFiles {
 public:
  static Result<SourceFiles> open(const std::string& out_dir, const std::string& id, int width, int height, double fps,
                                  const ImportOptions& options);
  Status add_frame(const cv::Mat& bgr);
  // Writes the rows (one per frame added, frame numbers set here) and the calibration, closes the video.
  Status finish(std::vector<TelemetrySample> rows, const CameraCalibration& calibration, SceneUav* entry);
  int64_t frames() const { return frames_; }

 private:
  std::string out_dir_, id_;
  std::shared_ptr<class VideoWriter> writer_;
  int64_t frames_ = 0;
};

// A warning logged and kept in the summary.
void warn(ImportSummary* summary, const std::string& text);
// Capture times made strictly increasing (a photo's whole seconds can repeat), warned about.
void make_increasing(std::vector<TelemetrySample>* rows, const std::string& what, ImportSummary* summary);
// The camera: the calibration file, else a horizontal field of view, else `fallback` when valid.
Result<CameraCalibration> camera_for(const ImportOptions& o, int width, int height, const CameraIntrinsics* fallback,
                                     const std::string& what);

Result<ImportSummary> import_photos(const std::string& folder, const std::string& out_dir, const ImportOptions& o);

}  // namespace skystitch::import_detail
