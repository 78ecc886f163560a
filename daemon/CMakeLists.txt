touchdown_library(td_planner_stage SOURCES planner_stage.cc DEPS td_planner td_link td_common)

touchdown_library(td_daemon_config
  SOURCES config_node.cc planner_config.cc world_config.cc
  DEPS td_sim td_planner_stage yaml-cpp)

touchdown_library(td_eval
  SOURCES eval_common.cc eval_depth.cc eval_landing.cc eval_motion.cc eval_target.cc report.cc
  DEPS td_detection td_stamping td_tracking td_depth td_depth_peers td_capture td_map td_map_export td_sim opencv_imgcodecs opencv_imgproc opencv_calib3d)

touchdown_library(td_pipeline
  SOURCES daemon_config.cc monitor.cc pipeline.cc pipeline_config.cc replay.cc sim_mission.cc mission_support.cc flight_mission.cc
  DEPS td_eval td_daemon_config td_planner_stage td_link td_detection td_stamping td_tracking td_depth td_map td_map_export td_capture td_camera td_sim)

add_executable(touchdown touchdown_main.cc cli_args.cc calib_commands.cc detect_commands.cc link_commands.cc motion_commands.cc)
target_link_libraries(touchdown PRIVATE td_pipeline td_daemon_config td_planner_stage td_eval td_calib td_capture td_sim opencv_imgproc opencv_imgcodecs)

add_executable(touchdownd touchdownd_main.cc cli_args.cc)
target_link_libraries(touchdownd PRIVATE td_pipeline td_daemon_config td_planner_stage)

touchdown_test(td_daemon_test SOURCES world_config_test.cc daemon_config_test.cc monitor_test.cc DEPS td_pipeline td_daemon_config td_eval)
