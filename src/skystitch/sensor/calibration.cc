#include "skystitch/sensor/calibration.h"

#include <cmath>

#include <Eigen/Dense>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>

#include "skystitch/geometry/rotation.h"

namespace skystitch {

CameraCalibration::CameraCalibration() : body_from_camera(default_body_from_camera()) {}

namespace {

Status read_matrix(const cv::FileStorage& fs, const std::string& path, const char* name, int rows, int cols,
                   cv::Mat* out) {
  const cv::FileNode node = fs[name];
  if (node.empty()) return Status::error(path + ": missing field '" + name + "'");
  cv::Mat m;
  try {
    node >> m;
  } catch (const std::exception&) {
    return Status::error(path + ": field '" + name + "' is not an OpenCV matrix");
  }
  if (m.empty() || (rows > 0 && m.rows != rows) || (cols > 0 && m.cols != cols)) {
    return Status::error(path + ": field '" + name + "' must be a " + std::to_string(rows) + "x" +
                         std::to_string(cols) + " matrix");
  }
  m.convertTo(*out, CV_64F);
  if (!cv::checkRange(*out)) return Status::error(path + ": field '" + name + "' holds NaN or infinity");
  return Status();
}


Status read_size(const cv::FileStorage& fs, const std::string& path, CameraIntrinsics* in) {
  for (const char* key : {"image_width", "image_height"}) {
    if (fs[key].empty() || !fs[key].isInt()) return Status::error(path + ": missing or non-integer field '" + key + "'");
  }
  in->width = static_cast<int>(fs["image_width"]);
  in->height = static_cast<int>(fs["image_height"]);
  if (in->width <= 0 || in->height <= 0 || in->width > 65536 || in->height > 65536)
    return Status::error(path + ": 'image_width' and 'image_height' must be in [1, 65536]");
  return Status();
}

Status read_lens(const cv::FileStorage& fs, const std::string& path, CameraIntrinsics* in) {
  cv::Mat k;
  if (Status s = read_matrix(fs, path, "camera_matrix", 3, 3, &k); !s) return s;
  cv::cv2eigen(k, in->camera_matrix);
  const Eigen::Matrix3d& km = in->camera_matrix;
  if (km(0, 0) <= 0 || km(1, 1) <= 0 || km(2, 0) != 0 || km(2, 1) != 0 || km(2, 2) != 1) {
    return Status::error(path + ": 'camera_matrix' must be [fx s cx; 0 fy cy; 0 0 1] with fx, fy > 0");
  }
  if (!fs["distortion_coefficients"].empty()) {
    cv::Mat d;
    if (Status s = read_matrix(fs, path, "distortion_coefficients", -1, -1, &d); !s) return s;
    in->distortion.assign(d.begin<double>(), d.end<double>());
    if (d.total() < 4) return Status::error(path + ": 'distortion_coefficients' needs at least 4 values");
  }
  return Status();
}

Status read_mounting(const cv::FileStorage& fs, const std::string& path, Eigen::Matrix3d* body_from_camera) {
  if (fs["body_from_camera"].empty()) return Status();
  cv::Mat b;
  if (Status s = read_matrix(fs, path, "body_from_camera", 3, 3, &b); !s) return s;
  cv::cv2eigen(b, *body_from_camera);
  const Eigen::Matrix3d& r = *body_from_camera;
  if ((r * r.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-5 || r.determinant() < 0) {
    return Status::error(path + ": 'body_from_camera' is not a rotation matrix (orthonormal, det +1)");
  }
  return Status();
}

Result<CameraCalibration> read_calibration_file(const std::string& path) {
  cv::FileStorage fs;
  if (!fs.open(path, cv::FileStorage::READ)) return Status::error(path + ": cannot open calibration file");
  if (!fs.root().isMap()) return Status::error(path + ": not an OpenCV YAML/XML map of calibration fields");
  CameraCalibration c;
  if (Status s = read_size(fs, path, &c.intrinsics); !s) return s;
  if (Status s = read_lens(fs, path, &c.intrinsics); !s) return s;
  if (Status s = read_mounting(fs, path, &c.body_from_camera); !s) return s;
  return c;
}

}  // namespace

Result<CameraCalibration> read_calibration(const std::string& path) {
  // OpenCV's parser throws on damaged files, and not only cv::Exception (a truncated file has given
  // std::length_error): whatever the file holds, the answer is a message naming it.
  try {
    return read_calibration_file(path);
  } catch (const std::exception& e) {
    std::string what = e.what();
    if (const size_t nl = what.find('\n'); nl != std::string::npos) what.resize(nl);
    return Status::error(path + ": not a valid OpenCV YAML/XML calibration file (" + what + ")");
  }
}

Status write_calibration(const std::string& path, const CameraCalibration& c) {
  try {
    cv::FileStorage fs(path, cv::FileStorage::WRITE);
    if (!fs.isOpened()) return Status::error(path + ": cannot write calibration file");
    fs << "image_width" << c.intrinsics.width;
    fs << "image_height" << c.intrinsics.height;
    cv::Mat k, b;
    cv::eigen2cv(c.intrinsics.camera_matrix, k);
    cv::eigen2cv(c.body_from_camera, b);
    fs << "camera_matrix" << k;
    std::vector<double> d = c.intrinsics.distortion;
    if (d.empty()) d.assign(5, 0.0);
    fs << "distortion_coefficients" << cv::Mat(1, static_cast<int>(d.size()), CV_64F, d.data());
    fs << "body_from_camera" << b;
  } catch (const cv::Exception& e) {
    return Status::error(path + ": cannot write calibration file: " + e.what());
  }
  return Status();
}

bool telemetry_pose(const LocalEnu& enu, const CameraCalibration& calibration, const TelemetrySample& t,
                    CameraPose* pose) {
  if (!t.is_finite() || !(t.alt_agl_m > 0.1)) return false;
  const Eigen::Vector3d e =
      enu.enu_from_geodetic({t.lat_deg, t.lon_deg, enu.reference().alt_m + t.alt_agl_m});
  pose->position = Eigen::Vector3d(e.x(), e.y(), t.alt_agl_m);
  pose->enu_from_cam = camera_orientation(t, calibration.body_from_camera);
  return pose->position.allFinite() && pose->enu_from_cam.allFinite();
}

}  // namespace skystitch
