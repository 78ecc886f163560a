touchdown_test(td_integration_test
  SOURCES sim_integration_test.cc
  DEPS td_sim td_capture GDAL::GDAL opencv_imgproc)
