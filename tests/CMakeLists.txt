# Unit tests (Catch2 v2, one binary for the core) and end-to-end CLI tests.
include(Catch)

add_executable(test_core
  test_patch_light.cpp
  test_capture_config.cpp
  test_plan.cpp
  test_light_set.cpp
  test_simulator.cpp
  test_staged_output.cpp
  test_hsh_fit.cpp
  test_horizon.cpp
  test_rexr.cpp
  test_photo_stack.cpp
  test_ptm_jpeg.cpp
  test_shape.cpp
  test_batch.cpp
  test_lights.cpp
  test_enhance.cpp
  test_view.cpp
  test_reflectance.cpp
)
target_link_libraries(test_core PRIVATE screenlit::core Catch2::Catch2WithMain screenlit_warnings)
target_compile_definitions(test_core PRIVATE
  SCREENLIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  SCREENLIT_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
catch_discover_tests(test_core TEST_PREFIX "core: ")

if(SCREENLIT_BUILD_TOOLS)
  add_executable(test_cli test_cli.cpp)
  target_link_libraries(test_cli PRIVATE screenlit::core Catch2::Catch2WithMain screenlit_warnings)
  target_compile_definitions(test_cli PRIVATE
    SCREENLIT_CLI="$<TARGET_FILE:screenlit>"
    SCREENLIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    SCREENLIT_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
  add_dependencies(test_cli screenlit)
  catch_discover_tests(test_cli TEST_PREFIX "cli: ")
endif()

# The plugin read by 8 threads through one small ImageCache == single-threaded reads
# (`make tsan` runs this one under ThreadSanitizer).
add_executable(test_threads test_threads.cpp)
target_link_libraries(test_threads PRIVATE screenlit::core OpenImageIO::OpenImageIO screenlit_warnings)
add_dependencies(test_threads rexr_imageio)
add_test(NAME threads.imagecache
         COMMAND test_threads $<TARGET_FILE_DIR:rexr_imageio> ${CMAKE_CURRENT_BINARY_DIR}/threads-test)

# Every input that ever crashed a parser under `make fuzz` (tests/fuzz/regressions/TARGET/),
# replayed through the same target code (tests/fuzz/fuzz_targets.cpp) in this build — under
# `make asan` too. Each must end in a clean error or a clean read.
add_executable(fuzz_replay fuzz/fuzz_targets.cpp ${PROJECT_SOURCE_DIR}/plugin/rexrinput.cpp)
target_link_libraries(fuzz_replay PRIVATE screenlit::core screenlit::ocio OpenImageIO::OpenImageIO)
foreach(t rti ptm web rexr plugin lp capture config ocio plan part dome lights notes)
  file(GLOB regressions ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/regressions/${t}/*)
  list(FILTER regressions EXCLUDE REGEX "README")
  if(regressions)
    add_test(NAME fuzz.replay_${t} COMMAND fuzz_replay ${t} ${regressions})
    set_tests_properties(fuzz.replay_${t} PROPERTIES ENVIRONMENT
                         "SCREENLIT_FUZZ_OCIO=${PROJECT_SOURCE_DIR}/sample_configs/ocio-graycard")
  endif()
endforeach()

# Every fuzz target reads its seeds (valid files of every layout, and the tools' own) cleanly.
if(SCREENLIT_BUILD_TOOLS)
  add_test(NAME fuzz.seeds
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/replay_seeds.py $<TARGET_FILE:fuzz_replay>
                   $<TARGET_FILE:screenlit> ${CMAKE_CURRENT_BINARY_DIR}/fuzz-seeds ${PROJECT_SOURCE_DIR})
endif()

# The first hour of a new user: the README's commands as printed (in the source tree: it runs
# `make demo` there, as a user does), docs/cli.md against every --help, the usage messages.
if(SCREENLIT_BUILD_TOOLS)
  foreach(case readme clidocs messages)
    add_test(NAME newuser.${case}
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_newuser.py
                     $<TARGET_FILE:screenlit> ${PROJECT_SOURCE_DIR} $<TARGET_FILE_DIR:rexr_imageio> ${case})
    set_tests_properties(newuser.${case} PROPERTIES SKIP_RETURN_CODE 77)
  endforeach()
endif()

# The OIIO plugin through the real oiiotool / iinfo / iconvert / iv and Debian's Python.
if(SCREENLIT_BUILD_TOOLS)
  foreach(case doors subimages errors iv)
    add_test(NAME plugin.${case}
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_plugin.py
                     $<TARGET_FILE:screenlit> $<TARGET_FILE_DIR:rexr_imageio>
                     ${PROJECT_SOURCE_DIR}/sample_configs/single_monitor.json ${case})
  endforeach()
  set_tests_properties(plugin.iv PROPERTIES RUN_SERIAL TRUE SKIP_RETURN_CODE 77)
  # Adaptive capture: the issue's targets, a real shoot round by round, bad input.
  foreach(case targets folder errors)
    add_test(NAME adapt.${case}
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_adapt.py
                     $<TARGET_FILE:screenlit> ${PROJECT_SOURCE_DIR}/sample_configs/single_monitor.json ${case})
  endforeach()
  # Shape from the normals against the simulator's truth, the outputs, bad input.
  foreach(case truth outputs errors cloth)
    add_test(NAME shape.${case}
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_shape.py
                     $<TARGET_FILE:screenlit> ${PROJECT_SOURCE_DIR}/sample_configs/single_monitor.json ${case}
                     $<TARGET_FILE_DIR:rexr_imageio>)
  endforeach()
  # Glossy objects: the reflectance layer against the simulator's truth, PBR export (issue 34).
  foreach(case metal dielectric matte export)
    add_test(NAME glossy.${case}
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_glossy.py
                     $<TARGET_FILE:screenlit> ${PROJECT_SOURCE_DIR}/sample_configs/single_monitor.json ${case})
  endforeach()
  # Lights from spheres in the photos (highlight RTI), on the simulator's rigs.
  foreach(case cli errors calibrate)
    add_test(NAME lights.${case}
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_lights.py
                     $<TARGET_FILE:screenlit> ${PROJECT_SOURCE_DIR}/sample_configs ${case})
  endforeach()
  # .rti / .ptm / relight web: read as RTIViewer (and relight) render, convert, bad files.
  foreach(case viewer relight roundtrip errors)
    add_test(NAME rti.${case}
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_rti.py
                     $<TARGET_FILE:screenlit> $<TARGET_FILE_DIR:rexr_imageio>
                     ${PROJECT_SOURCE_DIR}/sample_configs/single_monitor.json ${case})
  endforeach()
  # The web capture page in headless Chromium (skipped, exit 77, without chromium/node/npm).
  add_test(NAME web.capture
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/web/run.sh capture_test.cjs $<TARGET_FILE:screenlit>
                   ${PROJECT_SOURCE_DIR}/sample_configs/single_monitor.json ${CMAKE_BINARY_DIR}/web-test)
  set_tests_properties(web.capture PROPERTIES SKIP_RETURN_CODE 77 RUN_SERIAL TRUE TIMEOUT 900)
  # The viewer (`screenlit view`) in headless Chromium: canvas vs relight, every mode, snapshot,
  # link, zoom with levels read on demand, token and loopback, bad and removed files.
  add_test(NAME web.view
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/web/run.sh view_test.cjs $<TARGET_FILE:screenlit>
                   ${PROJECT_SOURCE_DIR}/sample_configs/single_monitor.json ${CMAKE_BINARY_DIR}/web-test
                   $<TARGET_FILE_DIR:rexr_imageio>)
  set_tests_properties(web.view PROPERTIES SKIP_RETURN_CODE 77 RUN_SERIAL TRUE TIMEOUT 900)
  # The published site (`screenlit publish`) from a plain static server: canvas vs relight in
  # every mode it offers, levels and tiles, the snapshot, bad input.
  add_test(NAME web.publish
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/web/run.sh publish_test.cjs $<TARGET_FILE:screenlit>
                   ${PROJECT_SOURCE_DIR}/sample_configs/single_monitor.json ${CMAKE_BINARY_DIR}/web-test)
  set_tests_properties(web.publish PROPERTIES SKIP_RETURN_CODE 77 RUN_SERIAL TRUE TIMEOUT 600)
  # The scholar's tools (measure, annotate, compare, IIIF) in the viewer and a published site:
  # rulers against the pixel size, the height profile, annotations saved and reloaded, the split
  # and side-by-side views against relight, the IIIF manifest and tiles against the specs' rules.
  add_test(NAME web.annotate
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/web/run.sh annotate_test.cjs $<TARGET_FILE:screenlit>
                   ${PROJECT_SOURCE_DIR}/sample_configs/single_monitor.json ${CMAKE_BINARY_DIR}/web-test)
  set_tests_properties(web.annotate PROPERTIES SKIP_RETURN_CODE 77 RUN_SERIAL TRUE TIMEOUT 600)
  # Fault injection: SIGKILL during fit, a full disk, broken and changing inputs.
  foreach(case kill disk inputs)
    add_test(NAME faults.${case}
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_faults.py
                     $<TARGET_FILE:screenlit> ${PROJECT_SOURCE_DIR}/sample_configs/single_monitor.json ${case})
  endforeach()
  set_tests_properties(faults.kill PROPERTIES TIMEOUT 1200)
  # Many captures and tiled fits: here (--local) and through a real single-node Slurm
  # (tests/slurm/cluster.sh; .ci/run starts one; skipped, 77, without Slurm and root).
  foreach(case local slurm errors)
    add_test(NAME batch.${case}
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_batch.py
                     $<TARGET_FILE:screenlit> ${PROJECT_SOURCE_DIR}/sample_configs/single_monitor.json ${case}
                     ${PROJECT_SOURCE_DIR})
  endforeach()
  set_tests_properties(batch.slurm PROPERTIES SKIP_RETURN_CODE 77 RUN_SERIAL TRUE TIMEOUT 900)
  # Gray card → OCIO config → calibrated fit, through ociocheck and oiiotool.
  foreach(case card fit sim errors)
    add_test(NAME color.${case}
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_color.py
                     $<TARGET_FILE:screenlit> ${PROJECT_SOURCE_DIR}/sample_configs/single_monitor.json ${case})
  endforeach()
endif()

# `make asan`: the Python and shell tests run Debian's (uninstrumented) python3, oiiotool and
# iv, which load the instrumented plugin; ASan's runtime must then be loaded first. Leaks are
# not checked in those hosts (Python and OIIO keep caches until exit); the core and CLI tests
# check them.
if(SCREENLIT_SANITIZE STREQUAL "address" AND SCREENLIT_BUILD_TOOLS)
  # libstdc++ is preloaded too: Python does not link it, and ASan's __cxa_throw interceptor
  # must find the real one when it starts (else the plugin's first throw aborts ASan).
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libasan.so
                  OUTPUT_VARIABLE screenlit_libasan OUTPUT_STRIP_TRAILING_WHITESPACE)
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libstdc++.so
                  OUTPUT_VARIABLE screenlit_libstdcxx OUTPUT_STRIP_TRAILING_WHITESPACE)
  get_property(screenlit_tests DIRECTORY PROPERTY TESTS)
  foreach(t ${screenlit_tests})
    if(t MATCHES "^(plugin|adapt|rti|shape|color|faults|batch)\\.")
      set_property(TEST ${t} APPEND PROPERTY ENVIRONMENT
                   "LD_PRELOAD=${screenlit_libasan}:${screenlit_libstdcxx}" "ASAN_OPTIONS=detect_leaks=0:halt_on_error=1")
    endif()
  endforeach()
endif()
