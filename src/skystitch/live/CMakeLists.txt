skystitch_add_module(NAME live
  SOURCES frame_set_sync.cc receiver.cc stream_config.cc live_stats.cc live_station.cc uav_stream.cc node_frames.cc map_sink.cc
  PUBLIC_LIBS skystitch_net skystitch_station skystitch_io skystitch_util nlohmann_json::nlohmann_json
  PRIVATE_LIBS spdlog::spdlog Threads::Threads)

skystitch_add_test(NAME live_unit_test SOURCES frame_set_sync_test.cc
  LIBS skystitch_live)
skystitch_add_test(NAME uav_stream_test SOURCES uav_stream_test.cc
  LIBS skystitch_live skystitch_sim TIMEOUT 600)
skystitch_add_test(NAME node_frames_test SOURCES node_frames_test.cc
  LIBS skystitch_live opencv_imgproc TIMEOUT 600)
