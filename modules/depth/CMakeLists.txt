touchdown_library(td_depth
  SOURCES planar_parallax.cc pose_refiner.cc reference_plane.cc depth_mapper.cc
  DEPS td_common opencv_imgproc)

# OpenCV StereoSGBM on pose-rectified pairs: the peer RMFPP is measured against.
touchdown_library(td_depth_peers
  SOURCES sgbm_baseline.cc
  DEPS td_common opencv_calib3d opencv_imgproc)

touchdown_test(td_depth_test
  SOURCES planar_parallax_test.cc depth_mapper_test.cc
  DEPS td_depth td_depth_peers td_sim td_capture)

touchdown_benchmark(td_depth_benchmark SOURCES planar_parallax_benchmark.cc DEPS td_depth td_depth_peers td_sim)
