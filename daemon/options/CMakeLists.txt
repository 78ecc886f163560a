# Config files -> Options structs: the only place YAML configs are read.
# td_world_config: the world YAML <-> sim::RenderJob (the sim mission and the
# truth metrics read a sequence's world.yaml through it). td_options:
# touchdownd's config, on top of every component's Options.
touchdown_library(td_world_config SOURCES config_node.cc key_table.cc world_config.cc DEPS td_sim yaml-cpp)
touchdown_library(td_options
  SOURCES daemon_config.cc pipeline_config.cc planner_config.cc
  DEPS td_world_config td_mission td_planner_stage)
touchdown_test(td_options_test SOURCES world_config_test.cc daemon_config_test.cc DEPS td_options)
