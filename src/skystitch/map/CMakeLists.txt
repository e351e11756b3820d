skystitch_add_module(NAME map
  SOURCES tile_map.cc seam_cut.cc pose_graph.cc keyframe_store.cc mapper.cc mapper_solve.cc mapper_pairs.cc mapper_heights.cc mapper_dense.cc point_tracks.cc map_export.cc map_raster.cc height_map.cc
  PUBLIC_LIBS skystitch_util skystitch_geo skystitch_geometry skystitch_sensor skystitch_feature
    skystitch_match skystitch_estimate opencv_core Eigen3::Eigen
  PRIVATE_LIBS opencv_imgproc opencv_imgcodecs opencv_calib3d opencv_video opencv_stitching Ceres::ceres GDAL::GDAL spdlog::spdlog)

skystitch_add_test(NAME map_test SOURCES tile_map_test.cc keyframe_store_test.cc height_map_test.cc map_export_test.cc
  LIBS skystitch_map skystitch_geometry opencv_imgproc opencv_imgcodecs nlohmann_json::nlohmann_json)
skystitch_add_test(NAME pose_graph_test SOURCES pose_graph_test.cc LIBS skystitch_map)
