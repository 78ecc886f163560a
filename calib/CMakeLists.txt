touchdown_library(td_calib
  SOURCES chessboard_calibration.cc rotation_calibration.cc
  DEPS td_common opencv_calib3d opencv_imgproc opencv_imgcodecs PRIVATE_DEPS Ceres::ceres)

touchdown_test(td_calib_test SOURCES calibration_test.cc DEPS td_calib td_sim)
