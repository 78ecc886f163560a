touchdown_library(td_link SOURCES protocol.cc serial_port.cc pty_bridge.cc waypoint.cc DEPS td_common Boost::headers Threads::Threads)
touchdown_test(td_link_test SOURCES protocol_test.cc serial_port_test.cc DEPS td_link)

# libFuzzer target for the decoder (clang only): `make fuzz`.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang" AND TOUCHDOWN_FUZZ)
  add_executable(td_link_decoder_fuzzer decoder_fuzzer.cc protocol.cc)
  target_include_directories(td_link_decoder_fuzzer PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(td_link_decoder_fuzzer PRIVATE Eigen3::Eigen)
  # -fno-sanitize-recover: a UBSan finding aborts the run, so it fails CI instead of scrolling past.
  target_compile_options(td_link_decoder_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -g -O1)
  target_link_options(td_link_decoder_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
  set_target_properties(td_link_decoder_fuzzer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
endif()

# MAVLink 2 (issue 24): the codec, and the vehicle adapter on top of it.
touchdown_library(td_mavlink SOURCES mavlink/mavlink.cc mavlink/connection.cc mavlink/vehicle.cc DEPS td_link PRIVATE_DEPS OpenSSL::Crypto)
touchdown_test(td_mavlink_test SOURCES mavlink/mavlink_test.cc mavlink/vehicle_test.cc DEPS td_mavlink PROPERTIES RESOURCE_LOCK mavlink_udp)
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang" AND TOUCHDOWN_FUZZ)
  add_executable(td_mavlink_decoder_fuzzer mavlink/decoder_fuzzer.cc mavlink/mavlink.cc)
  target_include_directories(td_mavlink_decoder_fuzzer PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(td_mavlink_decoder_fuzzer PRIVATE OpenSSL::Crypto)
  target_compile_options(td_mavlink_decoder_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -g -O1)
  target_link_options(td_mavlink_decoder_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
  set_target_properties(td_mavlink_decoder_fuzzer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
endif()
