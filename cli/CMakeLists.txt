# The `screenlit` executable: one file per command, each the same shape (command.h).
add_executable(screenlit
  main.cpp
  progress.cpp
  cmd_plan.cpp
  cmd_simulate.cpp
  cmd_fit.cpp
  cmd_relight.cpp
  cmd_eval.cpp
  cmd_info.cpp
  cmd_convert.cpp
  cmd_bench.cpp
  cmd_study.cpp
  cmd_adapt.cpp
  cmd_graycard.cpp
)
target_compile_definitions(screenlit PRIVATE SCREENLIT_VERSION="${PROJECT_VERSION}")
target_link_libraries(screenlit PRIVATE screenlit::core screenlit::ocio CLI11::CLI11 nlohmann_json::nlohmann_json
                      screenlit_warnings)
install(TARGETS screenlit RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
