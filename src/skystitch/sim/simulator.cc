#include "skystitch/sim/simulator.h"

#include <filesystem>
#include <fstream>
#include <limits>
#include <mutex>
#include <set>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "skystitch/io/scene.h"
#include "skystitch/sensor/calibration.h"
#include "skystitch/sim/renderer.h"
#include "skystitch/sim/truth.h"
#include "skystitch/util/progress.h"
#include "skystitch/util/thread_pool.h"
#include "skystitch/util/timer.h"

namespace skystitch {

namespace fs = std::filesystem;

namespace {

constexpr const char* kVersion = "skystitch simulate 0.1.0";

// Makes `dir` ready: created if missing; if it has files, only an earlier scene may be replaced, and
// only with `overwrite`; then just that scene's files are removed.
Status prepare_output_dir(const std::string& dir, bool overwrite) {
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec)) return Status::error(dir + ": exists and is not a directory");
  fs::create_directories(dir, ec);
  if (ec) return Status::error(dir + ": cannot create directory: " + ec.message());
  if (fs::is_empty(dir, ec)) return Status();
  const bool is_scene = fs::exists(fs::path(dir) / "scene.json") || fs::exists(fs::path(dir) / "truth");
  if (!is_scene) return Status::error(dir + ": directory is not empty and holds no scene; choose another --out");
  if (!overwrite) return Status::error(dir + ": already holds a scene; pass --force to replace it");
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    const bool ours = name == "scene.json" || name == "camera.yaml" || name == "truth" ||
                      (name.rfind("uav", 0) == 0 && (entry.path().extension() == ".mp4" || entry.path().extension() == ".csv"));
    if (ours) fs::remove_all(entry.path(), ec);
  }
  return Status();
}

nlohmann::json options_json(const SimulatorOptions& o) {
  const FormationOptions& f = o.formation;
  const MotionOptions& m = o.motion;
  const SensorErrorOptions& e = o.errors;
  const PhotometricOptions& p = o.photometric;
  const GroundOptions& g = o.ground;
  return {
      {"seconds", o.seconds},
      {"fps", o.fps},
      {"seed", o.seed},
      {"start_time_us", o.start_time_us},
      {"formation",
       {{"mode", f.path ? "path" : "grid"},
        {"rows", f.rows},
        {"cols", f.cols},
        {"overlap", f.overlap},
        {"altitude_m", f.altitude_m},
        {"heading_deg", f.heading_deg},
        {"speed_mps", f.speed_mps},
        {"path_heading_deg", f.path_heading_deg},
        {"path_shape", enum_name(kPathShapeNames, f.path_shape)},
        {"strips", f.strips},
        {"strip_spacing_m", f.strip_spacing_m},
        {"cross_separation_m", f.cross_separation_m}}},
      {"camera",
       {{"width", o.camera.width},
        {"height", o.camera.height},
        {"diagonal_fov_deg", o.camera.diagonal_fov_deg},
        {"supersample", o.camera.supersample},
        {"k1", o.camera.k1},
        {"k2", o.camera.k2}}},
      {"motion",
       {{"wind_deg", m.wind_deg},
        {"wind_tau_s", m.wind_tau_s},
        {"yaw_wander_deg", m.yaw_wander_deg},
        {"position_wander_m", m.position_wander_m},
        {"altitude_wander_m", m.altitude_wander_m},
        {"lateral_drift_m", m.lateral_drift_m}}},
      {"errors",
       {{"gps_error_m", e.gps_error_m},
        {"gps_tau_s", e.gps_tau_s},
        {"altitude_noise_m", e.altitude_noise_m},
        {"attitude_noise_deg", e.attitude_noise_deg},
        {"yaw_noise_deg", e.yaw_noise_deg},
        {"time_offset_ms", e.time_offset_ms},
        {"gps_white_m", e.gps_white_m},
        {"altitude_white_m", e.altitude_white_m},
        {"attitude_white_deg", e.attitude_white_deg},
        {"yaw_white_deg", e.yaw_white_deg}}},
      {"photometric",
       {{"exposure_spread", p.exposure_spread},
        {"white_balance_spread", p.white_balance_spread},
        {"noise_sigma", p.noise_sigma}}},
      {"ground",
       {{"texture", g.texture_path},
        {"texture_gsd_m", g.texture_gsd_m},
        {"surface", enum_name(kSurfaceNames, g.surface)},
        {"relief",
         {{"shape", enum_name(kReliefShapeNames, g.relief.shape)},
          {"height_m", g.relief.height_m},
          {"scale_m", g.relief.scale_m}}},
        {"tiling", enum_name(kGroundTilingNames, g.tiling)},
        {"objects", g.objects},
        {"object_speed_mps", g.object_speed_mps}}},
      {"rangefinder",
       {{"kind", enum_name(kRangefinderKindNames, o.rangefinder.kind)},
        {"cone_deg", o.rangefinder.cone()},
        {"noise_m", o.rangefinder.noise()},
        {"max_range_m", o.rangefinder.max_range()}}},
      {"failures",
       {{"bursts", o.failures.bursts},
        {"burst_frames", o.failures.burst_frames},
        {"kind", enum_name(kFailureKindNames, o.failures.kind)},
        {"blur_sigma_px", o.failures.blur_sigma_px}}},
  };
}

template <typename M>
nlohmann::json matrix_json(const M& m) {
  nlohmann::json j = nlohmann::json::array();
  for (int r = 0; r < m.rows(); ++r) {
    for (int c = 0; c < m.cols(); ++c) j.push_back(m(r, c));
  }
  return j;
}

// Restores OpenCV's thread count when the simulation ends (workers render in parallel themselves).
class OpenCvThreads {
 public:
  explicit OpenCvThreads(int n) : saved_(cv::getNumThreads()) { cv::setNumThreads(n); }
  ~OpenCvThreads() { cv::setNumThreads(saved_); }

 private:
  int saved_;
};

}  // namespace

namespace {

// One simulation: what every UAV's worker reads, and what they report.
struct SimRun {
  const SimulatorOptions& options;
  const SimulateRunOptions& run;
  const std::string& out_dir;
  const Scenario& scenario;
  const GroundTexture& ground;
  const std::vector<MovingObject>& objects;
  const std::vector<FailureBurst>& bursts;
  VideoWriterOptions video;
  ProgressBar& progress;
  std::atomic<bool> cancelled{false};
  std::vector<double> min_valid;  // the worst valid fraction of each UAV's frames
};

// A provoked failure burst over this frame of this UAV, if any.
void apply_failures(const SimRun& r, int uav, int f, cv::Mat* bgr) {
  for (const FailureBurst& b : r.bursts) {
    if (b.uav != uav || f < b.first_frame || f >= b.first_frame + b.frames) continue;
    if (r.options.failures.kind == FailureKind::kFlat) {
      bgr->setTo(cv::mean(*bgr));
    } else {
      cv::GaussianBlur(*bgr, *bgr, cv::Size(0, 0), r.options.failures.blur_sigma_px);
    }
  }
}

// One UAV's video, telemetry and truth, frame by frame.
Status simulate_uav(SimRun& r, int uav) {
  const std::string id = r.scenario.uav_id(uav);
  auto telemetry_csv = CsvWriter::open((fs::path(r.out_dir) / (id + ".csv")).string(), kTelemetryCsvHeader);
  if (!telemetry_csv.ok()) return telemetry_csv.status();
  auto truth_csv = CsvWriter::open((fs::path(r.out_dir) / "truth" / (id + ".csv")).string(), kTruthCsvHeader);
  if (!truth_csv.ok()) return truth_csv.status();
  std::unique_ptr<VideoWriter> writer;
  if (r.run.write_video) {
    auto w = VideoWriter::open((fs::path(r.out_dir) / (id + ".mp4")).string(), r.options.camera.width,
                               r.options.camera.height, r.video);
    if (!w.ok()) return w.status();
    writer = std::move(*w);
  }
  RenderedFrame rendered;
  for (int f = 0; f < r.options.frame_count(); ++f) {
    if (r.cancelled || (r.run.cancel && r.run.cancel->load())) {
      r.cancelled = true;
      break;
    }
    const UavFrame sample = r.scenario.sample(uav, f);
    TruthSample truth;
    truth.frame = f;
    truth.t_us = sample.t_us;
    truth.position = sample.position;
    truth.attitude = sample.attitude;
    truth.ground_from_cam = sample.ground_from_cam;
    truth.valid_fraction = std::numeric_limits<double>::quiet_NaN();  // not rendered
    if (writer) {
      render_frame(r.scenario, r.ground, r.objects, uav, sample, &rendered);
      truth.valid_fraction = rendered.valid_fraction;
      apply_failures(r, uav, f, &rendered.bgr);
      if (Status s = writer->write(rendered.bgr); !s) return s;
    }
    r.min_valid[uav] = std::min(r.min_valid[uav], truth.valid_fraction);
    write_telemetry_row(**telemetry_csv, sample.telemetry);
    write_truth_row(**truth_csv, truth);
    r.progress.advance();
  }
  if (writer) {
    if (Status s = writer->close(); !s) return s;
  }
  if (Status s = (*telemetry_csv)->close(); !s) return s;
  return (*truth_csv)->close();
}

// Moving objects at every capture time of every UAV.
std::vector<ObjectTruth> object_truth(const Scenario& scenario, const std::vector<MovingObject>& objects, int frames) {
  std::vector<ObjectTruth> rows;
  if (objects.empty()) return rows;
  std::set<int64_t> times;
  for (int uav = 0; uav < scenario.uav_count(); ++uav)
    for (int f = 0; f < frames; ++f) times.insert(scenario.nominal_t_us(f) + scenario.time_offset_us(uav));
  for (int64_t t_us : times) {
    for (size_t i = 0; i < objects.size(); ++i) {
      const MovingObject::State s = objects[i].state_at(scenario.seconds_since_start(t_us));
      rows.push_back({static_cast<int>(i), t_us, s.centre.x(), s.centre.y(), s.heading_deg, objects[i].length_m,
                      objects[i].width_m});
    }
  }
  return rows;
}

nlohmann::json truth_json(const SimRun& r) {
  const SimulatorOptions& options = r.options;
  const Eigen::Vector4d extent = r.ground.extent_enu();
  nlohmann::json failures = nlohmann::json::array();
  for (const FailureBurst& b : r.bursts)
    failures.push_back({{"id", r.scenario.uav_id(b.uav)}, {"first_frame", b.first_frame}, {"frames", b.frames},
                        {"kind", enum_name(kFailureKindNames, options.failures.kind)}});
  nlohmann::json uavs = nlohmann::json::array();
  for (int uav = 0; uav < r.scenario.uav_count(); ++uav) {
    const std::string id = r.scenario.uav_id(uav);
    const auto gain = r.scenario.gain_bgr(uav);
    uavs.push_back({{"id", id}, {"truth", "truth/" + id + ".csv"},
                    {"slot_enu_m", {r.scenario.slot(uav).x(), r.scenario.slot(uav).y()}},
                    {"time_offset_us", r.scenario.time_offset_us(uav)},
                    {"gain_bgr", {gain[0], gain[1], gain[2]}}});
  }
  return {
      {"generator", kVersion},
      {"options", options_json(options)},
      {"ground",
       {{"surface", enum_name(kSurfaceNames, options.ground.surface)},
        {"relief", r.scenario.terrain().to_json()},
        {"texture", fs::absolute(options.ground.texture_path).string()},
        {"texture_width_px", r.ground.bgr().cols},
        {"texture_height_px", r.ground.bgr().rows},
        {"gsd_m", r.ground.gsd_m()},
        {"extent_enu_m",
         {{"e_min", extent[0]}, {"n_min", extent[1]}, {"e_max", extent[2]}, {"n_max", extent[3]}}},
        {"tex_from_ground", matrix_json(r.ground.tex_from_ground())},
        {"fill_bgr", {kFillBgr[0], kFillBgr[1], kFillBgr[2]}}}},
      {"camera",
       {{"camera_matrix", matrix_json(r.scenario.intrinsics().camera_matrix)},
        {"body_from_camera", matrix_json(r.scenario.body_from_camera())}}},
      {"rendering",
       {{"filter",
         "supersample x supersample samples per pixel averaged (pixel-area integration), each a "
         "trilinear mipmap lookup (Gaussian pyramid), bilinear lookups in 1/32 px steps"},
        {"pixel_convention", "pixel centres on integer coordinates"},
        {"noise", "additive, per pixel and channel, std noise_sigma grey levels, then rounding to 8 bits"},
        {"gain", "per-channel multiplicative gain_bgr applied to the texture before noise"},
        {"objects",
         "flat textured patches composited over the ground (over relief: flat at the height under "
         "their centre)"},
        {"relief",
         "each sample's ray traced against the relief (heights sampled every 5 cm, bilinear), the "
         "mip level scaled by the range"}}},
      {"uavs", uavs},
      {"objects_csv", "truth/objects.csv"},
      {"failures", failures},
  };
}

// The truth files, then scene.json last (an interrupted run leaves no scene readers would take
// for complete).
Status write_scene_files(const SimRun& r) {
  const fs::path dir(r.out_dir);
  if (Status s = write_objects_csv((dir / "truth" / "objects.csv").string(),
                                   object_truth(r.scenario, r.objects, r.options.frame_count()));
      !s)
    return s;
  {
    std::ofstream out(dir / "truth" / "scene_truth.json");
    out << truth_json(r).dump(2) << "\n";
    if (!out) return Status::error(r.out_dir + "/truth/scene_truth.json: write failed");
  }
  SceneInfo scene;
  scene.reference = r.options.reference;
  scene.fps = r.options.fps;
  for (int uav = 0; uav < r.scenario.uav_count(); ++uav) {
    const std::string id = r.scenario.uav_id(uav);
    // Without video the scene is not stitchable: keep the video key honest but empty.
    scene.uavs.push_back({id, r.run.write_video ? id + ".mp4" : kNotRendered, id + ".csv", "camera.yaml"});
  }
  scene.extra["generator"] = kVersion;
  scene.extra["truth"] = "truth/scene_truth.json";
  return write_scene(r.out_dir, scene);
}

void warn_if_beyond_texture(const Scenario& scenario, const GroundTexture& ground) {
  const Eigen::Vector4d cover = scenario.nominal_coverage_enu();
  const Eigen::Vector4d extent = ground.extent_enu();
  if (cover[0] < extent[0] || cover[1] < extent[1] || cover[2] > extent[2] || cover[3] > extent[3]) {
    spdlog::warn(
        "the formation sees ground from E {:.1f}..{:.1f} m, N {:.1f}..{:.1f} m but the texture covers only "
        "E {:.1f}..{:.1f} m, N {:.1f}..{:.1f} m: pixels beyond it get the fill colour (see valid_frac in the truth)",
        cover[0], cover[2], cover[1], cover[3], extent[0], extent[2], extent[1], extent[3]);
  }
}

// Every UAV on its worker (each renders whole frames; OpenCV's own threads only help when the UAVs
// cannot keep all busy). The first error stops the others.
Status simulate_uavs(SimRun& r) {
  const int uavs = r.scenario.uav_count();
  const size_t threads = r.run.threads > 0 ? static_cast<size_t>(r.run.threads)
                                           : std::max<size_t>(1, std::thread::hardware_concurrency());
  const size_t workers = std::min<size_t>(threads, static_cast<size_t>(uavs));
  OpenCvThreads cv_threads(workers >= threads ? 1 : static_cast<int>(threads));
  ThreadPool pool(workers);
  std::mutex error_mutex;
  Status first_error;
  pool.parallel_for(static_cast<size_t>(uavs), [&](size_t index) {
    if (Status s = simulate_uav(r, static_cast<int>(index)); !s) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (first_error.ok()) first_error = s;
      r.cancelled = true;
    }
  });
  return first_error;
}

}  // namespace

Result<SimulateReport> simulate_scene(const SimulatorOptions& options, const std::string& out_dir,
                                      const SimulateRunOptions& run) {
  const Stopwatch watch;
  if (Status s = options.check().status("simulate"); !s) return s;
  if (Status s = run.check().status("simulate"); !s) return s;
  VideoWriterOptions video = run.video;
  video.fps = static_cast<int>(std::lround(options.fps));
  if (std::abs(video.fps - options.fps) > 1e-9) return Status::error("--fps must be a whole number for H.264 output");
  video.gop = std::max(1, video.fps);
  if (Status s = video.check().status("simulate: video encoder"); !s) return s;
  const Scenario scenario(options);
  const Eigen::Vector4d coverage = scenario.nominal_coverage_enu();
  auto ground = GroundTexture::load(options.ground, &coverage);
  if (!ground.ok()) return ground.status();
  if (ground->mirrored() && options.ground.tiling == GroundTiling::kAuto) {
    spdlog::info("the flight covers E {:.0f}..{:.0f} m, N {:.0f}..{:.0f} m, beyond the texture: it is "
                 "mirrored about its edges (--ground-tiling)",
                 coverage[0], coverage[2], coverage[1], coverage[3]);
  }
  if (Status s = prepare_output_dir(out_dir, run.overwrite); !s) return s;
  fs::create_directories(fs::path(out_dir) / "truth");
  const std::vector<MovingObject> objects = make_moving_objects(scenario, *ground);
  warn_if_beyond_texture(scenario, *ground);
  CameraCalibration calibration;
  calibration.intrinsics = scenario.intrinsics();
  calibration.body_from_camera = scenario.body_from_camera();
  if (Status s = write_calibration((fs::path(out_dir) / "camera.yaml").string(), calibration); !s) return s;
  const int uavs = scenario.uav_count(), frames = options.frame_count();
  spdlog::info("simulating {} UAV{} x {} frames ({}x{} px, {:.0f} fps, {:.1f} s) into {}", uavs, uavs == 1 ? "" : "s",
               frames, options.camera.width, options.camera.height, options.fps, options.seconds, out_dir);
  ProgressBar progress("simulate", static_cast<int64_t>(uavs) * frames, "frames", run.progress);
  const std::vector<FailureBurst> bursts = options.failure_bursts();
  SimRun r{options, run, out_dir, scenario, *ground, objects, bursts, video, progress, {},
           std::vector<double>(static_cast<size_t>(uavs), 1.0)};
  if (Status s = simulate_uavs(r); !s) return s;
  progress.finish();
  SimulateReport report;
  report.uavs = uavs;
  report.frames_per_uav = frames;
  report.cancelled = r.cancelled.load();
  for (double v : r.min_valid) report.min_valid_fraction = std::min(report.min_valid_fraction, v);
  if (report.cancelled) {
    spdlog::warn("simulation interrupted: {} holds an incomplete scene without scene.json", out_dir);
  } else if (Status s = write_scene_files(r); !s) {
    return s;
  }
  report.seconds = watch.elapsed_s();
  return report;
}

}  // namespace skystitch
