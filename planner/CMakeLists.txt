touchdown_library(td_planner SOURCES planner.cc DEPS td_common td_link)
touchdown_test(td_planner_test SOURCES planner_test.cc DEPS td_planner)
