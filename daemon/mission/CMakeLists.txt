# One run of touchdownd: replay, the closed-loop sim mission, flight; the
# report writer and the truth metrics. May include: daemon/pipeline,
# daemon/monitor, daemon/options/world_config.h, sim/, map/, modules/.
touchdown_library(td_mission
  SOURCES report.cc landing_truth.cc fault_campaign.cc monitor_flood.cc mission_support.cc mission_runner.cc replay.cc sim_mission.cc sim_operator.cc flight_mission.cc
  DEPS td_pipeline td_sources td_planner_stage td_monitor td_world_config td_map_export td_sim td_camera td_capture td_link)
touchdown_test(td_fault_campaign_test SOURCES fault_campaign_test.cc report_test.cc sim_operator_test.cc DEPS td_mission yaml-cpp)
