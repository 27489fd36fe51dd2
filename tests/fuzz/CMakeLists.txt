# libFuzzer targets (`make fuzz`): one binary, linked once per parser as fuzz_TARGET (the
# name picks the target). Only configured with -DSCREENLIT_FUZZ=ON and clang (the top-level
# CMakeLists then adds the sanitizer flags). The plugin's source is compiled in, so that
# the `plugin` target drives the real ImageInput.
set(screenlit_fuzz_targets rti ptm web rexr plugin lp capture config ocio plan part dome lights)
add_executable(fuzz_screenlit fuzz_targets.cpp ${PROJECT_SOURCE_DIR}/plugin/rexrinput.cpp)
target_compile_definitions(fuzz_screenlit PRIVATE SCREENLIT_LIBFUZZER=1)
target_compile_options(fuzz_screenlit PRIVATE -fsanitize=fuzzer)
target_link_options(fuzz_screenlit PRIVATE -fsanitize=fuzzer)
target_link_libraries(fuzz_screenlit PRIVATE screenlit::core screenlit::ocio OpenImageIO::OpenImageIO)
foreach(t ${screenlit_fuzz_targets})
  add_custom_command(TARGET fuzz_screenlit POST_BUILD
                     COMMAND ${CMAKE_COMMAND} -E create_symlink fuzz_screenlit fuzz_${t}
                     WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
endforeach()
