touchdown_library(td_map
  SOURCES elevation_map.cc landing.cc
  DEPS td_common)

touchdown_test(td_map_test SOURCES elevation_map_test.cc landing_test.cc DEPS td_map)
