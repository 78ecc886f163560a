touchdown_library(td_capture
  SOURCES sequence.cc
  DEPS td_common opencv_imgcodecs yaml-cpp)

touchdown_test(td_capture_test SOURCES sequence_test.cc DEPS td_capture)
