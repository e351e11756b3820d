skystitch_add_module(NAME track
  SOURCES frame_flow.cc temporal_filter.cc
  PUBLIC_LIBS skystitch_estimate opencv_core Eigen3::Eigen
  PRIVATE_LIBS opencv_imgproc opencv_video)

skystitch_add_test(NAME track_test SOURCES frame_flow_test.cc temporal_filter_test.cc
  LIBS skystitch_track skystitch_sim opencv_imgproc opencv_imgcodecs)
