// The importer's common parts (importer_common.h) and its photo folders.
#include <algorithm>
#include <cmath>
#include <filesystem>

#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "skystitch/io/video.h"
#include "skystitch/offline/importer_common.h"
#include "skystitch/sensor/exif.h"
#include "skystitch/util/progress.h"

namespace skystitch::import_detail {

namespace fs = std::filesystem;

Result<SourceFiles> SourceFiles::open(const std::string& out_dir, const std::string& id, int width, int height,
                                      double fps, const ImportOptions& options) {
  if (width < 2 || height < 2) return Status::error(id + ": frames of " + std::to_string(width) + "x" +
                                                    std::to_string(height) + " px cannot be encoded");
  VideoWriterOptions w;
  w.fps = std::max(1, static_cast<int>(std::lround(fps)));
  w.gop = w.fps;
  w.crf = options.crf;
  auto writer = VideoWriter::open((fs::path(out_dir) / (id + ".mp4")).string(), width, height, w);
  if (!writer.ok()) return writer.status();
  SourceFiles f;
  f.out_dir_ = out_dir;
  f.id_ = id;
  f.writer_ = std::shared_ptr<VideoWriter>(std::move(*writer));
  return f;
}

Status SourceFiles::add_frame(const cv::Mat& bgr) {
  cv::Mat frame = bgr.isContinuous() ? bgr : bgr.clone();
  if (Status s = writer_->write(frame); !s.ok()) return s;
  ++frames_;
  return Status::ok_status();
}

Status SourceFiles::finish(std::vector<TelemetrySample> rows, const CameraCalibration& calibration, SceneUav* entry) {
  if (static_cast<int64_t>(rows.size()) != frames_)
    throw std::logic_error("SourceFiles::finish: " + std::to_string(rows.size()) + " rows for " +
                           std::to_string(frames_) + " frames");
  for (size_t k = 0; k < rows.size(); ++k) rows[k].frame = static_cast<int64_t>(k);
  if (Status s = writer_->close(); !s.ok()) return s;
  const std::string csv = id_ + ".csv", yaml = id_ + ".yaml";
  if (Status s = write_telemetry_csv((fs::path(out_dir_) / csv).string(), rows); !s.ok()) return s;
  if (Status s = write_calibration((fs::path(out_dir_) / yaml).string(), calibration); !s.ok()) return s;
  *entry = SceneUav{id_, id_ + ".mp4", csv, yaml};
  return Status::ok_status();
}

void warn(ImportSummary* summary, const std::string& text) {
  spdlog::warn("{}", text);
  summary->warnings.push_back(text);
}

void make_increasing(std::vector<TelemetrySample>* rows, const std::string& what, ImportSummary* summary) {
  int moved = 0;
  for (size_t k = 1; k < rows->size(); ++k) {
    if ((*rows)[k].t_us > (*rows)[k - 1].t_us) continue;
    (*rows)[k].t_us = (*rows)[k - 1].t_us + 1;
    ++moved;
  }
  if (moved > 0) warn(summary, what + ": " + std::to_string(moved) + " capture times repeat; moved on by 1 us each");
}

Result<CameraCalibration> camera_for(const ImportOptions& o, int width, int height, const CameraIntrinsics* fallback,
                                     const std::string& what) {
  CameraCalibration c;
  if (!o.calibration_path.empty()) {
    auto file = read_calibration(o.calibration_path);
    if (!file.ok()) return file.status();
    if (file->intrinsics.width != width || file->intrinsics.height != height)
      return Status::error(o.calibration_path + ": calibrated for " + std::to_string(file->intrinsics.width) + "x" +
                           std::to_string(file->intrinsics.height) + ", but " + what + " is " + std::to_string(width) +
                           "x" + std::to_string(height));
    return *file;
  }
  if (o.hfov_deg > 0.0) {
    c.intrinsics = intrinsics_from_fov(width, height, o.hfov_deg, vertical_fov_deg(width, height, o.hfov_deg));
    return c;
  }
  if (fallback != nullptr && fallback->check()) {
    c.intrinsics = *fallback;
    return c;
  }
  return Status::error(what + ": nothing gives the camera's intrinsics: give --calibration FILE or --hfov DEG");
}

namespace {

bool is_photo(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".jpg" || ext == ".jpeg" || ext == ".tif" || ext == ".tiff" || ext == ".png" || ext == ".dng";
}

Result<std::vector<PhotoMetadata>> read_folder(const std::string& folder, ImportSummary* summary) {
  std::vector<fs::path> paths;
  for (const auto& e : fs::directory_iterator(folder))
    if (e.is_regular_file() && is_photo(e.path())) paths.push_back(e.path());
  std::sort(paths.begin(), paths.end());
  if (paths.empty()) return Status::error(folder + ": no photos (.jpg, .tif, .png, .dng) in the folder");
  std::vector<PhotoMetadata> photos;
  for (const fs::path& p : paths) {
    std::string warnings;
    auto m = read_photo_metadata(p.string(), &warnings);
    if (!warnings.empty()) warn(summary, warnings);
    if (!m.ok()) {
      warn(summary, m.status().message() + " (left out)");
      continue;
    }
    if (!m->lat_deg) warn(summary, p.string() + ": no GPS position; the stitcher must place it from the images");
    photos.push_back(std::move(*m));
  }
  if (photos.empty()) return Status::error(folder + ": no photo could be read");
  std::stable_sort(photos.begin(), photos.end(), [](const PhotoMetadata& a, const PhotoMetadata& b) {
    return a.capture_us.value_or(0) < b.capture_us.value_or(0);
  });
  return photos;
}

Result<cv::Mat> load(const PhotoMetadata& p, int width, int height) {
  cv::Mat bgr = cv::imread(p.path, cv::IMREAD_COLOR);
  if (bgr.empty()) return Status::error(p.path + ": cannot decode the image");
  if (bgr.cols < width || bgr.rows < height)
    return Status::error(p.path + ": the image is " + std::to_string(bgr.cols) + "x" + std::to_string(bgr.rows));
  return bgr(cv::Rect(0, 0, width, height)).clone();
}

// One source per photo, all at the first photo's capture time.
Status photos_as_sources(const std::vector<PhotoMetadata>& photos, const std::string& out_dir, const ImportOptions& o,
                         SceneInfo* scene, ImportSummary* summary) {
  const int64_t instant = photos.front().capture_us.value_or(0);
  ProgressBar bar("import photos", static_cast<int64_t>(photos.size()), "photos", o.progress);
  for (size_t k = 0; k < photos.size(); ++k) {
    const PhotoMetadata& p = photos[k];
    const int w = p.width & ~1, h = p.height & ~1;
    char id[32];
    std::snprintf(id, sizeof id, "p%02zu", k);
    const auto intrinsics = intrinsics_from_photo(p);
    auto camera = camera_for(o, w, h, intrinsics ? &*intrinsics : nullptr, p.path);
    if (!camera.ok()) return camera.status();
    auto files = SourceFiles::open(out_dir, id, w, h, 1.0, o);
    if (!files.ok()) return files.status();
    auto image = load(p, w, h);
    if (!image.ok()) return image.status();
    if (Status s = files->add_frame(*image); !s.ok()) return s;
    TelemetrySample row = telemetry_from_photo(p, 0);
    row.t_us = instant;
    summary->frames_without_telemetry += !row.is_finite();
    scene->uavs.emplace_back();
    if (Status s = files->finish({row}, *camera, &scene->uavs.back()); !s.ok()) return s;
    bar.advance();
  }
  return Status::ok_status();
}

// One source whose frames are the photos in capture order.
Status photos_as_sequence(const std::vector<PhotoMetadata>& photos, const std::string& out_dir, const ImportOptions& o,
                          SceneInfo* scene, ImportSummary* summary) {
  const int w = photos.front().width & ~1, h = photos.front().height & ~1;
  for (const PhotoMetadata& p : photos)
    if ((p.width & ~1) != w || (p.height & ~1) != h)
      return Status::error(p.path + ": " + std::to_string(p.width) + "x" + std::to_string(p.height) +
                           " px, unlike the first photo in capture order, " + photos.front().path + " (" +
                           std::to_string(w) + "x" + std::to_string(h) +
                           "): one source needs one size; import with --as-sources");
  const auto intrinsics = intrinsics_from_photo(photos.front());
  auto camera = camera_for(o, w, h, intrinsics ? &*intrinsics : nullptr, photos.front().path);
  if (!camera.ok()) return camera.status();
  auto files = SourceFiles::open(out_dir, "uav00", w, h, 1.0, o);
  if (!files.ok()) return files.status();
  std::vector<TelemetrySample> rows;
  ProgressBar bar("import photos", static_cast<int64_t>(photos.size()), "photos", o.progress);
  for (const PhotoMetadata& p : photos) {
    auto image = load(p, w, h);
    if (!image.ok()) return image.status();
    if (Status s = files->add_frame(*image); !s.ok()) return s;
    rows.push_back(telemetry_from_photo(p, 0));
    summary->frames_without_telemetry += !rows.back().is_finite();
    bar.advance();
  }
  make_increasing(&rows, "photos", summary);
  scene->uavs.emplace_back();
  return files->finish(rows, *camera, &scene->uavs.back());
}

}  // namespace

Result<ImportSummary> import_photos(const std::string& folder, const std::string& out_dir, const ImportOptions& o) {
  ImportSummary summary;
  summary.kind = "photos";
  auto photos = read_folder(folder, &summary);
  if (!photos.ok()) return photos.status();
  SceneInfo scene;
  scene.fps = 1.0;
  const Status s = o.as_sources ? photos_as_sources(*photos, out_dir, o, &scene, &summary)
                                : photos_as_sequence(*photos, out_dir, o, &scene, &summary);
  if (!s.ok()) return s;
  // The reference: the first photo with a position, on the ground below it (its altitude less its
  // height above the take-off point).
  for (const PhotoMetadata& p : *photos) {
    if (!p.lat_deg) continue;
    const double alt = p.absolute_altitude_m.value_or(p.gps_altitude_m.value_or(0.0));
    scene.reference = {*p.lat_deg, *p.lon_deg, alt - p.relative_altitude_m.value_or(0.0)};
    break;
  }
  if (Status w = write_scene(out_dir, scene); !w.ok()) return w;
  summary.sources = static_cast<int>(scene.uavs.size());
  summary.frames = static_cast<int64_t>(photos->size());
  return summary;
}

}  // namespace skystitch::import_detail
