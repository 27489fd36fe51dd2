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

include(GNUInstallDirs)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(ScreenlitDependencies)   # find_package calls + Debian 12 config fixes

# Warning flags travel with an INTERFACE target (as pbrt does), not the global flags.
add_library(screenlit_warnings INTERFACE)
target_compile_options(screenlit_warnings INTERFACE -Wall -Wextra -Wno-unused-parameter)

add_subdirectory(core)
add_subdirectory(ocio)
add_subdirectory(plugin)
if(SCREENLIT_BUILD_TOOLS)
  add_subdirectory(cli)
endif()
if(SCREENLIT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
