skystitch_add_module(NAME klv
  SOURCES klv.cc st0601.cc eg0104.cc uav_set.cc
  PUBLIC_LIBS skystitch_util)

skystitch_add_test(NAME klv_test SOURCES klv_test.cc LIBS skystitch_klv skystitch_io opencv_core)
