# The two executables: one file per `touchdown` subcommand (commands.h);
# the mains only dispatch. May include anything.
touchdown_library(td_cli SOURCES cli_args.cc stop_signals.cc DEPS td_common glog::glog Threads::Threads)
target_include_directories(td_cli PRIVATE ${CLI11_INCLUDE_DIR})
add_executable(touchdown
  touchdown_main.cc render.cc contact_sheet.cc eval.cc eval_depth.cc eval_landing.cc eval_motion.cc eval_target.cc eval_campaign.cc
  eval_altitude.cc eval_calib.cc export.cc replay.cc calib.cc render_calib.cc detect.cc planner.cc flightsim.cc pty_bridge.cc)
target_link_libraries(touchdown PRIVATE td_cli td_eval td_options td_mission td_calib td_capture td_sim opencv_imgproc opencv_imgcodecs)
add_executable(touchdownd touchdownd_main.cc)
target_link_libraries(touchdownd PRIVATE td_cli td_options td_mission)
touchdown_test(td_cli_test SOURCES cli_args_test.cc DEPS td_cli)
