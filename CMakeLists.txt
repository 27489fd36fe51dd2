# screenlit — relightable images captured with computer monitors.
cmake_minimum_required(VERSION 3.16)
project(screenlit VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(SCREENLIT_BUILD_TOOLS "Build the screenlit command-line tool" ON)
option(SCREENLIT_BUILD_TESTS "Build the unit and integration tests" ON)
option(SCREENLIT_FUZZ "Build only the core and the libFuzzer targets, with ASan+UBSan (clang)" OFF)
if(SCREENLIT_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SCREENLIT_FUZZ needs clang (make fuzz sets CXX=clang++)")
  endif()
  # address,undefined by default; `make fuzz FUZZ_SANITIZE=undefined` trades ASan for speed
  # (OpenEXR's per-file compressor buffers cost ASan ~30 ms a file), and the corpus it
  # grows is then replayed under ASan (`make fuzz-replay`).
  set(SCREENLIT_FUZZ_SANITIZE "address,undefined" CACHE STRING "sanitizers of the fuzz build")
  add_compile_options(-fsanitize=fuzzer-no-link,${SCREENLIT_FUZZ_SANITIZE} -fno-sanitize-recover=undefined -g -O1)
  add_link_options(-fsanitize=${SCREENLIT_FUZZ_SANITIZE})
  set(SCREENLIT_BUILD_TOOLS OFF)
  set(SCREENLIT_BUILD_TESTS OFF)
endif()

# `make asan` / `make tsan`: the whole tree with sanitizers (gcc or clang).
#   address: AddressSanitizer + UndefinedBehaviorSanitizer, any report fails the test
#   thread:  ThreadSanitizer (make tsan builds the core, the plugin and the thread test)
set(SCREENLIT_SANITIZE "" CACHE STRING "Sanitizers: address (ASan+UBSan), thread (TSan), or empty")
if(SCREENLIT_SANITIZE STREQUAL "address")
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -g1)
  add_link_options(-fsanitize=address,undefined)
elseif(SCREENLIT_SANITIZE STREQUAL "thread")
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer -g1)
  add_link_options(-fsanitize=thread)
elseif(NOT SCREENLIT_SANITIZE STREQUAL "")
  message(FATAL_ERROR "SCREENLIT_SANITIZE: expected address, thread or empty, got '${SCREENLIT_SANITIZE}'")
endif()
if(SCREENLIT_SANITIZE AND SCREENLIT_FUZZ)
  message(FATAL_ERROR "SCREENLIT_FUZZ already builds with ASan+UBSan; leave SCREENLIT_SANITIZE empty")
endif()

include(GNUInstallDirs)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(ScreenlitDependencies)   # find_package calls + Debian 12 config fixes

# Warning flags travel with an INTERFACE target (as pbrt does), not the global flags.
add_library(screenlit_warnings INTERFACE)
target_compile_options(screenlit_warnings INTERFACE -Wall -Wextra -Wno-unused-parameter)

add_subdirectory(core)
if(SCREENLIT_FUZZ)
  add_subdirectory(ocio)
  add_subdirectory(tests/fuzz)
  return()
endif()
add_subdirectory(ocio)
add_subdirectory(plugin)
if(SCREENLIT_BUILD_TOOLS)
  add_subdirectory(cli)
endif()
if(SCREENLIT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
