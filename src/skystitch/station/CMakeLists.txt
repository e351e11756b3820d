skystitch_add_module(NAME station
  SOURCES frame_packet.cc uav_node.cc ground_station.cc pair_steps.cc temporal_steps.cc frame_record.cc
          stitch_run.cc frame_sink.cc map_session.cc map_files.cc map_outputs.cc map_terrain.cc
  PUBLIC_LIBS skystitch_map skystitch_align skystitch_compose skystitch_track skystitch_estimate skystitch_match skystitch_feature
              skystitch_io skystitch_klv skystitch_sensor skystitch_geometry skystitch_geo skystitch_util
              opencv_core nlohmann_json::nlohmann_json
  PRIVATE_LIBS opencv_imgproc opencv_imgcodecs spdlog::spdlog)

skystitch_add_test(NAME station_test SOURCES station_test.cc LIBS skystitch_station skystitch_sim)
