skystitch_add_module(NAME match
  SOURCES matcher.cc
  PUBLIC_LIBS skystitch_feature skystitch_geometry Eigen3::Eigen)

skystitch_add_test(NAME match_test SOURCES matcher_test.cc LIBS skystitch_match)
