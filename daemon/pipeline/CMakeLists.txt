# The threaded vision pipeline, its frame sources, and the planner stage.
# May include: modules/, map/, planner/, sim/ (the sim camera). Never
# daemon/mission, eval, options.
touchdown_library(td_planner_stage SOURCES planner_stage.cc DEPS td_planner td_link td_mavlink td_common)
touchdown_library(td_pipeline
  SOURCES pipeline.cc sequence_source.cc
  DEPS td_detection td_stamping td_tracking td_depth td_map td_capture td_common)
# The frame sources of the live modes: the simulated vehicle's camera and a live camera with the STATE feed.
touchdown_library(td_sources SOURCES sim_camera.cc live_camera.cc DEPS td_pipeline td_sim td_camera td_capture td_link)
