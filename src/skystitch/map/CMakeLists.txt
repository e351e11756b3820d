skystitch_add_module(NAME map
  SOURCES tile_map.cc
  PUBLIC_LIBS skystitch_util opencv_core Eigen3::Eigen
  PRIVATE_LIBS skystitch_geometry opencv_imgproc)

skystitch_add_test(NAME map_test SOURCES tile_map_test.cc LIBS skystitch_map skystitch_geometry opencv_imgproc)
