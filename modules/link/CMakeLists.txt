touchdown_library(td_link SOURCES protocol.cc DEPS td_common)
touchdown_test(td_link_test SOURCES protocol_test.cc DEPS td_link)
