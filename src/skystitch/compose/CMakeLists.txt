skystitch_add_module(NAME compose
  SOURCES canvas.cc compositor.cc placement.cc exposure.cc seams.cc tiled_renderer.cc multiband.cc lens.cc ground_crop.cc
  PUBLIC_LIBS skystitch_geometry skystitch_util opencv_core Eigen3::Eigen
  PRIVATE_LIBS opencv_imgproc opencv_calib3d)

skystitch_add_test(NAME compose_test SOURCES compose_test.cc ground_crop_test.cc LIBS skystitch_compose opencv_imgproc opencv_imgcodecs)
