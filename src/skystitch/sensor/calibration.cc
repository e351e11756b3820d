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
  } catch (const cv::Exception&) {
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

}  // namespace

Result<CameraCalibration> read_calibration(const std::string& path) {
  cv::FileStorage fs;
  try {
    if (!fs.open(path, cv::FileStorage::READ)) return Status::error(path + ": cannot open calibration file");
  } catch (const cv::Exception& e) {
    return Status::error(path + ": not a valid OpenCV YAML/XML file");
  }
  CameraCalibration c;
  if (fs["image_width"].empty() || !fs["image_width"].isInt()) {
    return Status::error(path + ": missing or non-integer field 'image_width'");
  }
  if (fs["image_height"].empty() || !fs["image_height"].isInt()) {
    return Status::error(path + ": missing or non-integer field 'image_height'");
  }
  c.intrinsics.width = static_cast<int>(fs["image_width"]);
  c.intrinsics.height = static_cast<int>(fs["image_height"]);
  if (c.intrinsics.width <= 0 || c.intrinsics.height <= 0) {
    return Status::error(path + ": 'image_width' and 'image_height' must be positive");
  }
  cv::Mat k;
  if (Status s = read_matrix(fs, path, "camera_matrix", 3, 3, &k); !s) return s;
  cv::cv2eigen(k, c.intrinsics.camera_matrix);
  const Eigen::Matrix3d& km = c.intrinsics.camera_matrix;
  if (km(0, 0) <= 0 || km(1, 1) <= 0 || km(2, 0) != 0 || km(2, 1) != 0 || km(2, 2) != 1) {
    return Status::error(path + ": 'camera_matrix' must be [fx s cx; 0 fy cy; 0 0 1] with fx, fy > 0");
  }
  if (!fs["distortion_coefficients"].empty()) {
    cv::Mat d;
    if (Status s = read_matrix(fs, path, "distortion_coefficients", -1, -1, &d); !s) return s;
    c.intrinsics.distortion.assign(d.begin<double>(), d.end<double>());
    if (d.total() < 4) return Status::error(path + ": 'distortion_coefficients' needs at least 4 values");
  }
  if (!fs["body_from_camera"].empty()) {
    cv::Mat b;
    if (Status s = read_matrix(fs, path, "body_from_camera", 3, 3, &b); !s) return s;
    cv::cv2eigen(b, c.body_from_camera);
    const Eigen::Matrix3d& r = c.body_from_camera;
    if ((r * r.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-5 || r.determinant() < 0) {
      return Status::error(path + ": 'body_from_camera' is not a rotation matrix (orthonormal, det +1)");
    }
  }
  return c;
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

}  // namespace skystitch
