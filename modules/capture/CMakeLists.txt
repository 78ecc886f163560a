touchdown_library(td_capture
  SOURCES sequence.cc recorder.cc undistort.cc frame_gate.cc
  DEPS td_common opencv_imgcodecs opencv_calib3d
  PRIVATE_DEPS yaml-cpp)

touchdown_test(td_capture_test SOURCES sequence_test.cc frame_gate_test.cc DEPS td_capture)

# Live cameras: Aravis (GigE Vision / USB3 Vision) and libdc1394 (FireWire).
touchdown_library(td_camera
  SOURCES camera.cc aravis_camera.cc dc1394_camera.cc
  DEPS td_common)
if(ARAVIS_FOUND)
  target_compile_definitions(td_camera PRIVATE TOUCHDOWN_HAVE_ARAVIS)
  target_link_libraries(td_camera PRIVATE PkgConfig::ARAVIS)
else()
  message(STATUS "Aravis (aravis-0.8) not found: touchdownd is built without GigE Vision cameras")
endif()
if(DC1394_FOUND)
  target_compile_definitions(td_camera PRIVATE TOUCHDOWN_HAVE_DC1394)
  target_link_libraries(td_camera PRIVATE PkgConfig::DC1394)
else()
  message(STATUS "libdc1394 not found: touchdownd is built without FireWire cameras")
endif()

# Against Aravis's fake GigE Vision camera (aravis-tools) on 127.0.0.1: one
# fake camera at a time (it binds the GVCP port).
touchdown_test(td_camera_test SOURCES camera_test.cc DEPS td_camera
  PROPERTIES RESOURCE_LOCK fake_gige_camera)

# libFuzzer target for the sequence text files (clang only): `make fuzz`.
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang" AND TOUCHDOWN_FUZZ)
  add_executable(td_sequence_fuzzer sequence_fuzzer.cc sequence.cc)
  target_include_directories(td_sequence_fuzzer PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(td_sequence_fuzzer PRIVATE td_common opencv_imgcodecs yaml-cpp)
  target_compile_options(td_sequence_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all -g -O1)
  target_link_options(td_sequence_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
  set_target_properties(td_sequence_fuzzer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
endif()
