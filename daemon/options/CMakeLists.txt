# Config files -> Options structs: the only place YAML configs are read.
# td_world_config: the world YAML <-> sim::RenderJob (the sim mission and the
# truth metrics read a sequence's world.yaml through it). td_options:
# touchdownd's config, on top of every component's Options.
touchdown_library(td_world_config SOURCES config_node.cc key_table.cc world_config.cc DEPS td_sim yaml-cpp)
touchdown_library(td_options
  SOURCES daemon_config.cc pipeline_config.cc planner_config.cc
  DEPS td_world_config td_mission td_planner_stage)
touchdown_test(td_options_test SOURCES world_config_test.cc daemon_config_test.cc DEPS td_options)

# make fuzz: the config reader under libFuzzer (clang; ASan+UBSan, recovery off). The
# readers' own sources are compiled into it (instrumented for coverage); the rest links plain.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang" AND TOUCHDOWN_FUZZ)
  add_executable(td_config_fuzzer config_fuzzer.cc config_node.cc key_table.cc daemon_config.cc pipeline_config.cc planner_config.cc
    world_config.cc)
  target_include_directories(td_config_fuzzer PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(td_config_fuzzer PRIVATE td_mission td_planner_stage td_sim yaml-cpp)
  target_compile_options(td_config_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -g -O1)
  target_link_options(td_config_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
  set_target_properties(td_config_fuzzer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
endif()
