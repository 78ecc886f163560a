touchdown_library(td_common
  SOURCES camera.cc clock.cc files.cc geodesy.cc image.cc pose.cc
  DEPS Eigen3::Eigen opencv_core ${GeographicLib_LIBRARIES} glog::glog Threads::Threads)
target_include_directories(td_common PUBLIC ${GeographicLib_INCLUDE_DIRS})

touchdown_test(td_common_test
  SOURCES bounded_queue_test.cc camera_test.cc clock_test.cc files_test.cc geodesy_test.cc pose_test.cc status_image_test.cc
  DEPS td_common opencv_calib3d GDAL::GDAL)
