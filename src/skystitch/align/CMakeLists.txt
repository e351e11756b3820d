skystitch_add_module(NAME align
  SOURCES overlap_graph.cc global_alignment.cc joint_solve.cc telemetry_consistency.cc
  PUBLIC_LIBS skystitch_geometry Eigen3::Eigen)

skystitch_add_test(NAME align_test SOURCES align_test.cc LIBS skystitch_align)
