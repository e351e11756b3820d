skystitch_add_module(NAME geo
  SOURCES wgs84.cc utm.cc
  PUBLIC_LIBS skystitch_util Eigen3::Eigen)

skystitch_add_test(NAME geo_test SOURCES wgs84_test.cc utm_test.cc LIBS skystitch_geo)
