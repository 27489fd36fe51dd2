# The `screenlit` executable: one file per command, each the same shape (command.h).
add_executable(screenlit
  main.cpp
  command.cpp
  progress_bar.cpp
  cmd_plan.cpp
  cmd_simulate.cpp
  cmd_fit.cpp
  fit_args.cpp
  colour_args.cpp
  jobs.cpp
  cmd_batch.cpp
  cmd_lights.cpp
  cmd_calibrate.cpp
  lights_args.cpp
  cmd_relight.cpp
  cmd_eval.cpp
  cmd_info.cpp
  cmd_convert.cpp
  cmd_export.cpp
  cmd_capture.cpp
  cmd_view.cpp
  cmd_publish.cpp
  local_server.cpp
  ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp
  cmd_bench.cpp
  cmd_study.cpp
  cmd_adapt.cpp
  cmd_graycard.cpp
  cmd_shape.cpp
)
# The capture and viewer pages (web/) embedded into the executable: regenerated when a file changes.
set(SCREENLIT_WEB_FILES ${PROJECT_SOURCE_DIR}/web/index.html ${PROJECT_SOURCE_DIR}/web/capture.js
    ${PROJECT_SOURCE_DIR}/web/style.css ${PROJECT_SOURCE_DIR}/web/view.html ${PROJECT_SOURCE_DIR}/web/view.js
    ${PROJECT_SOURCE_DIR}/web/view.css ${PROJECT_SOURCE_DIR}/web/static.js)
string(REPLACE ";" "|" _web_files "${SCREENLIT_WEB_FILES}")  # a list does not survive COMMAND
add_custom_command(OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp "-DFILES=${_web_files}"
          -DNAMESPACE=screenlit::cli -P ${PROJECT_SOURCE_DIR}/cmake/EmbedFiles.cmake
  DEPENDS ${SCREENLIT_WEB_FILES} ${PROJECT_SOURCE_DIR}/cmake/EmbedFiles.cmake
  COMMENT "Embedding the web pages (web/)" VERBATIM)
target_include_directories(screenlit PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
target_link_libraries(screenlit PRIVATE PkgConfig::HTTPLIB)
target_compile_definitions(screenlit PRIVATE SCREENLIT_VERSION="${PROJECT_VERSION}")
target_link_libraries(screenlit PRIVATE screenlit::core screenlit::ocio CLI11::CLI11 nlohmann_json::nlohmann_json
                      screenlit_warnings)
install(TARGETS screenlit RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
