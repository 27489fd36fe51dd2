# Finds screenlit's dependencies (all Debian 12 packages; see docs/architecture.md) and
# repairs the two defects of Debian 12's CMake configs (../shared notes, §6).

find_package(OpenImageIO 2.4 CONFIG REQUIRED)
# Debian defect 1: OpenImageIOConfig lists /usr/include/opencv4, which libopenimageio-dev
# does not install; CMake's generate step then fails. Drop the path.
get_target_property(_oiio_inc OpenImageIO::OpenImageIO INTERFACE_INCLUDE_DIRECTORIES)
list(FILTER _oiio_inc EXCLUDE REGEX "opencv4")
set_target_properties(OpenImageIO::OpenImageIO PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_oiio_inc}")

# Debian defect 2: OpenColorIOConfig lives in /usr/share/cmake (not searched) and its
# _IMPORT_PREFIX resolves to "", which makes the include dir "/include".
find_package(OpenColorIO 2.1 CONFIG REQUIRED HINTS /usr/share/cmake)
set_target_properties(OpenColorIO::OpenColorIO PROPERTIES INTERFACE_INCLUDE_DIRECTORIES /usr/include)

find_package(OpenEXR 3.1 CONFIG REQUIRED)
find_package(Eigen3 3.3 CONFIG REQUIRED)
find_package(nlohmann_json 3.10 CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Threads REQUIRED)
find_package(JPEG REQUIRED)   # libjpeg-turbo: the JPEG planes inside .ptm files and relight web folders
if(SCREENLIT_BUILD_TESTS)
  find_package(Catch2 2.13 CONFIG REQUIRED)
endif()
# FFTW (single precision, with its threads): the DCT that solves the Poisson equation of
# `screenlit shape`. Debian's libfftw3-dev ships pkg-config files but no usable CMake config.
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3F REQUIRED IMPORTED_TARGET fftw3f)
find_library(FFTW3F_THREADS_LIBRARY NAMES fftw3f_threads HINTS ${FFTW3F_LIBRARY_DIRS} REQUIRED)
add_library(screenlit_fftw INTERFACE)
target_link_libraries(screenlit_fftw INTERFACE ${FFTW3F_THREADS_LIBRARY} PkgConfig::FFTW3F Threads::Threads)
