skystitch_add_module(NAME geometry
  SOURCES rotation.cc homography.cc camera.cc polygon.cc orthorectify.cc
  PUBLIC_LIBS skystitch_util Eigen3::Eigen)

skystitch_add_test(NAME geometry_test SOURCES rotation_test.cc camera_test.cc orthorectify_test.cc LIBS skystitch_geometry)
