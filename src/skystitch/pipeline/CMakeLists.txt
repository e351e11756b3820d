skystitch_add_module(NAME pipeline
  SOURCES uav_node.cc uav_stream.cc uav_link.cc temporal.cc ground_station.cc offline_stitch.cc live_view.cc live_ground.cc
  PUBLIC_LIBS skystitch_align skystitch_compose skystitch_track skystitch_estimate skystitch_match skystitch_feature
              skystitch_io skystitch_klv skystitch_sensor skystitch_geometry skystitch_geo skystitch_util
              opencv_core nlohmann_json::nlohmann_json
  PRIVATE_LIBS opencv_imgproc opencv_imgcodecs spdlog::spdlog Threads::Threads)

skystitch_add_test(NAME pipeline_test SOURCES stitch_test.cc uav_stream_test.cc
  LIBS skystitch_pipeline skystitch_eval skystitch_sim TIMEOUT 600)

skystitch_add_test(NAME temporal_test SOURCES temporal_test.cc
  LIBS skystitch_pipeline skystitch_eval skystitch_sim TIMEOUT 900 COST 50)
