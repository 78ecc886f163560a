# The threaded vision pipeline, its frame sources, and the planner stage.
# May include: modules/, map/, planner/. Never daemon/mission, eval, options.
touchdown_library(td_planner_stage SOURCES planner_stage.cc DEPS td_planner td_link td_common)
touchdown_library(td_pipeline
  SOURCES pipeline.cc sequence_source.cc
  DEPS td_detection td_stamping td_tracking td_depth td_map td_capture td_common)
