skystitch_add_module(NAME io
  SOURCES video_writer.cc video_reader.cc scene.cc data_stream.cc recorded_scene.cc
  PUBLIC_LIBS skystitch_sensor skystitch_geo skystitch_util opencv_core nlohmann_json::nlohmann_json
  PRIVATE_LIBS PkgConfig::FFMPEG)

skystitch_add_test(NAME io_test SOURCES io_test.cc recorded_scene_test.cc LIBS skystitch_io opencv_imgproc)
