touchdown_test(td_integration_test
  SOURCES sim_integration_test.cc
  DEPS td_sim td_capture GDAL::GDAL opencv_imgproc)

# Command-line bad input: clear message naming the problem, non-zero exit.
add_test(NAME cli.render_missing_world
  COMMAND touchdown render --world /nonexistent/world.yaml --out /tmp/td-cli-never)
set_tests_properties(cli.render_missing_world PROPERTIES PASS_REGULAR_EXPRESSION "/nonexistent/world.yaml")
add_test(NAME cli.render_dem_world_needs_dem
  COMMAND touchdown render --world ${PROJECT_SOURCE_DIR}/config/worlds/dem-example.yaml --out /tmp/td-cli-never)
set_tests_properties(cli.render_dem_world_needs_dem PROPERTIES PASS_REGULAR_EXPRESSION "needs a DEM: pass --dem")
add_test(NAME cli.render_missing_dem
  COMMAND touchdown render --world ${PROJECT_SOURCE_DIR}/config/worlds/dem-example.yaml --dem /nonexistent/x.dt1 --out /tmp/td-cli-never)
set_tests_properties(cli.render_missing_dem PROPERTIES PASS_REGULAR_EXPRESSION "/nonexistent/x.dt1: cannot open")
add_test(NAME cli.render_unwritable_out
  COMMAND touchdown render --world ${PROJECT_SOURCE_DIR}/config/worlds/procedural.yaml --out /proc/td-cli-never/seq)
set_tests_properties(cli.render_unwritable_out PROPERTIES PASS_REGULAR_EXPRESSION "td-cli-never")
add_test(NAME cli.render_bad_option COMMAND touchdown render --world ${PROJECT_SOURCE_DIR}/config/worlds/procedural.yaml --out /tmp/td-cli-never --frames many)
set_tests_properties(cli.render_bad_option PROPERTIES PASS_REGULAR_EXPRESSION "--frames must be a number")
add_test(NAME cli.unknown_command COMMAND touchdown frobnicate)
set_tests_properties(cli.unknown_command PROPERTIES PASS_REGULAR_EXPRESSION "unknown command 'frobnicate'")
# A short render end to end through the CLI, then its contact sheet.
add_test(NAME cli.render_and_contact_sheet
  COMMAND sh -c "$<TARGET_FILE:touchdown> render --world ${PROJECT_SOURCE_DIR}/config/worlds/procedural.yaml --out ${CMAKE_BINARY_DIR}/cli-seq --frames 3 --size-m 400 --width 320 --height 240 --overwrite && $<TARGET_FILE:touchdown> contact-sheet ${CMAKE_BINARY_DIR}/cli-seq --out ${CMAKE_BINARY_DIR}/cli-sheet.png --count 3")
set_tests_properties(cli.render_and_contact_sheet PROPERTIES PASS_REGULAR_EXPRESSION "wrote .*cli-sheet.png \\(3 frames\\)")
