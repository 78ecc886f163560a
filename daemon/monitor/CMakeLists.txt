# The HTTP monitor (status page, live map, operator actions). May include: modules/common.
touchdown_library(td_monitor SOURCES monitor.cc DEPS td_common Threads::Threads PRIVATE_DEPS Boost::headers glog::glog)
touchdown_test(td_monitor_test SOURCES monitor_test.cc DEPS td_monitor)
