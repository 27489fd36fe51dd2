# The OpenImageIO plugin: rexr.imageio.so (format "rexr", extension .rexr).
# OIIO finds it through OIIO_LIBRARY_PATH (docs/plugin.md); `make` installs it into
# dist/lib/screenlit/oiio-plugins/.
add_library(rexr_imageio MODULE rexrinput.cpp)
set_target_properties(rexr_imageio PROPERTIES
  PREFIX "" OUTPUT_NAME "rexr.imageio" SUFFIX ".so"
  CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
target_link_libraries(rexr_imageio PRIVATE screenlit::formats OpenImageIO::OpenImageIO screenlit_warnings)
# Resolve everything at link time: a missing symbol must fail the build, not a user's app.
target_link_options(rexr_imageio PRIVATE -Wl,--no-undefined)
install(TARGETS rexr_imageio LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/screenlit/oiio-plugins)
