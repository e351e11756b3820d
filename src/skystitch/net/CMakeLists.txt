skystitch_add_module(NAME net
  SOURCES uav_link.cc http_view.cc mavlink_udp.cc
  PUBLIC_LIBS skystitch_station skystitch_klv skystitch_feature skystitch_util opencv_core
  PRIVATE_LIBS PkgConfig::HTTPLIB opencv_imgcodecs)
skystitch_embed_file(TARGET skystitch_net FILE web/index.html SYMBOL kIndexHtml)

skystitch_add_test(NAME net_test SOURCES uav_link_test.cc http_view_test.cc
  LIBS skystitch_net PkgConfig::HTTPLIB opencv_imgproc)
