skystitch_add_module(NAME eval
  SOURCES stitch_eval.cc
  PUBLIC_LIBS skystitch_sim skystitch_io skystitch_sensor skystitch_geometry skystitch_util nlohmann_json::nlohmann_json)
