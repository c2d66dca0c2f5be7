# The woc command: a thin front end over woc::toolkit and woc::runtime. Everything but main()
# is in woc_cli so tests can run the front end in-process.

add_library(woc_cli STATIC
  cli.cc
  commands.cc
  json_config.cc
  dataset_command.cc
  calibrate_command.cc
  demo_command.cc
  detect_command.cc
  synth_command.cc
  features_command.cc
  eval_command.cc
  export_command.cc
  info_command.cc
  model_command.cc
  option_checks.cc
  report_command.cc
  reproduce_command.cc
  shared_options.cc
  train_command.cc
)
target_include_directories(woc_cli PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}")
target_link_libraries(woc_cli PUBLIC woc::toolkit CLI11::CLI11)
woc_set_warnings(woc_cli)

add_executable(woc main.cc)
target_link_libraries(woc PRIVATE woc_cli)
# Export symbols so stack traces printed with --verbose name the functions.
set_target_properties(woc PROPERTIES ENABLE_EXPORTS ON)
woc_set_warnings(woc)
install(TARGETS woc RUNTIME DESTINATION "${CMAKE_INSTALL_BINDIR}" COMPONENT tools)
