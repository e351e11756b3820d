#include "skystitch/exe/import_command.h"

#include <cstdio>

#include "skystitch/exe/cli_options.h"

namespace skystitch {

CLI::App* add_import_command(CLI::App& app, ImportCommandArgs& a) {
  CLI::App* sub = app.add_subcommand(
      "import",
      "Make a scene directory from real drone data: a video with embedded KLV (MISB ST 0601 or EG 0104), a video "
      "plus a DJI SRT file (--srt) or a MAVLink .tlog (--tlog), or a folder of photos with EXIF/XMP (a sequence of "
      "one source, or --as-sources). Then stitch, eval, bench and uav take it.");
  ImportOptions& o = a.options;
  sub->add_option("SOURCE", a.source, "A video file, or a folder of photos (path)")->required();
  sub->add_option("--out", a.out_dir, "The scene directory to write (path)")->required();
  add_enum_option(sub, "--kind", o.kind, kImportKindNames,
                  "What SOURCE is; auto: a folder is photos, a video with --srt or --tlog those, else KLV (name)");
  sub->add_option("--srt", o.srt_path, "The video's DJI SRT telemetry file (path)")->check(CLI::ExistingFile);
  sub->add_option("--tlog", o.tlog_path, "The flight's MAVLink telemetry log, QGroundControl .tlog (path)")
      ->check(CLI::ExistingFile);
  sub->add_option("--time-offset", o.time_offset_s,
                  "tlog: the video's first frame less the log's first ATTITUDE, in seconds; SRT: added to the "
                  "video time (s)")
      ->capture_default_str();
  sub->add_option("--calibration", o.calibration_path, "The camera's calibration, camera.yaml (path)")
      ->check(CLI::ExistingFile);
  sub->add_option("--hfov", o.hfov_deg, "Without a calibration: the camera's horizontal field of view (deg)")
      ->check(CLI::Range(0.0, 179.0))
      ->capture_default_str();
  sub->add_flag("--as-sources", o.as_sources, "Photos: every photo its own source at one instant (flag)");
  sub->add_option("--crf", o.crf, "x264 quality of the re-encoded videos, 0 best .. 51 worst (CRF)")
      ->check(CLI::Range(0, 51))
      ->capture_default_str();
  sub->add_option("--frames", o.max_frames, "Videos: at most this many frames, 0 = all (count)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  sub->add_flag("--quiet", a.quiet, "No progress bar (flag)");
  return sub;
}

int run_import_command(ImportCommandArgs& a) {
  a.options.progress = !a.quiet;
  auto r = import_scene(a.source, a.out_dir, a.options);
  if (!r.ok()) {
    std::fprintf(stderr, "skystitch import: error: %s\n", r.status().message().c_str());
    return 1;
  }
  std::printf("imported %s: %d source%s, %lld frames, %lld without usable telemetry", r->kind.c_str(), r->sources,
              r->sources == 1 ? "" : "s", static_cast<long long>(r->frames),
              static_cast<long long>(r->frames_without_telemetry));
  if (r->kind == "klv") std::printf(", %lld holding the last KLV unit", static_cast<long long>(r->frames_held));
  std::printf("; %zu warnings -> %s\n", r->warnings.size(), a.out_dir.c_str());
  return 0;
}

}  // namespace skystitch
