touchdown_library(td_stamping SOURCES analytic.cc gpsins_history.cc iekf.cc marginal_prior.cc stamper.cc window_ba.cc DEPS td_common td_tracking opencv_calib3d PRIVATE_DEPS Ceres::ceres)
touchdown_test(td_stamping_test SOURCES window_ba_test.cc DEPS td_stamping td_sim td_capture)
touchdown_test(td_iekf_test SOURCES iekf_test.cc DEPS td_stamping td_sim)
touchdown_test(td_marginal_prior_test SOURCES marginal_prior_test.cc DEPS td_stamping Ceres::ceres)
