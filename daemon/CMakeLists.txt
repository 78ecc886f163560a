# touchdownd and the touchdown tool, one library per room. Data flows
#   options ─▶ mission ─▶ pipeline ─▶ modules/, map/, planner/
#   eval ─▶ mission (reports, truth metrics) ─▶ pipeline
#   commands ─▶ everything above (the mains only dispatch)
# and no arrow runs back: the pipeline never includes mission, eval or options.
add_subdirectory(pipeline)
add_subdirectory(monitor)
add_subdirectory(mission)
add_subdirectory(options)
add_subdirectory(eval)
add_subdirectory(commands)
