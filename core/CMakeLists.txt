# screenlit core: the library every part links (math, geometry, file formats, simulator).
add_library(screenlit_core STATIC
  src/adapt.cpp
  src/batch.cpp
  src/capture_config.cpp
  src/cast_shadows.cpp
  src/convert.cpp
  src/evaluate.cpp
  src/fit.cpp
  src/fit_plan.cpp
  src/compact_basis.cpp
  src/height_grid.cpp
  src/hsh_fit.cpp
  src/horizon.cpp
  src/model_choice.cpp
  src/photometric_stereo.cpp
  src/graycard.cpp
  src/hsh.cpp
  src/photo_stack.cpp
  src/relight.cpp
  src/enhance.cpp
  src/view_pyramid.cpp
  src/publish.cpp
  src/rti_formats.cpp
  src/ptm_jpeg.cpp
  src/sampled_region.cpp
  src/shoot.cpp
  src/rexr.cpp
  src/compact.cpp
  src/image_io.cpp
  src/jpeg_codec.cpp
  src/json_reader.cpp
  src/light_field.cpp
  src/light_set.cpp
  src/monitor.cpp
  src/parse.cpp
  src/patch_light.cpp
  src/plan.cpp
  src/plot.cpp
  src/simulator.cpp
  src/dome_sim.cpp
  src/sphere_lights.cpp
  src/calibrate.cpp
  src/staged_output.cpp
  src/normal_integration.cpp
  src/shape.cpp
  src/study.cpp
)
add_library(screenlit::core ALIAS screenlit_core)
target_include_directories(screenlit_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# PIC and hidden symbols: the core is linked into the OIIO plugin, which lives inside
# other people's programs.
set_target_properties(screenlit_core PROPERTIES POSITION_INDEPENDENT_CODE ON
                      CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
target_link_libraries(screenlit_core
  PUBLIC  Threads::Threads
  PRIVATE OpenImageIO::OpenImageIO OpenEXR::OpenEXR nlohmann_json::nlohmann_json Eigen3::Eigen JPEG::JPEG screenlit_fftw screenlit_warnings)
