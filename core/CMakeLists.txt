# screenlit core: six libraries in layers, each in its own folder, each linking only the layers
# below it (docs/architecture.md draws them):
#
#   base     errors, vectors, progress, threads, JSON, staged outputs, image I/O, photo stacks
#   model    the relightable's data model, HSH, the sampled region, the horizon, photometric
#            stereo, the compact layout's model, relighting and the enhancement modes
#   formats  .rexr (write, read, the pre-open check), .rti/.ptm/relight web, the compact encoder,
#            conversions
#   capture  monitors, patches, capture configs and plans, light sets and fields, the simulators,
#            lights from spheres, calibration, the gray card
#   fit      the fit, its tiles, the model choice, cast shadows, normal integration and shape,
#            evaluation, the study, batches, shoots and adaptive capture
#   view     the viewer's pyramid and the published site
#
# A layer's headers are in <layer>/include/screenlit/ (its API) and <layer>/internal/ (headers
# the layers above build on, not an API); <layer>/src/ holds its sources and the headers only it
# uses. The include directories a layer sees are its own and those below it, so an upward
# include does not compile. The OIIO plugin links formats (and so model and base) only: no FFTW,
# no simulator, no fit.

# PIC and hidden symbols: the core is linked into the OIIO plugin, which lives inside
# other people's programs.
function(screenlit_layer name)
  cmake_parse_arguments(L "" "" "SOURCES;LAYERS;PRIVATE_DEPS" ${ARGN})
  add_library(screenlit_${name} STATIC ${L_SOURCES})
  add_library(screenlit::${name} ALIAS screenlit_${name})
  set(dir ${CMAKE_CURRENT_SOURCE_DIR}/${name})
  target_include_directories(screenlit_${name} PUBLIC ${dir}/include)
  if(EXISTS ${dir}/internal)
    target_include_directories(screenlit_${name} PUBLIC ${dir}/internal)
  endif()
  target_include_directories(screenlit_${name} PRIVATE ${dir}/src)
  set_target_properties(screenlit_${name} PROPERTIES POSITION_INDEPENDENT_CODE ON
                        CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
  foreach(below ${L_LAYERS})
    target_link_libraries(screenlit_${name} PUBLIC screenlit_${below})
  endforeach()
  target_link_libraries(screenlit_${name} PRIVATE ${L_PRIVATE_DEPS} screenlit_warnings)
endfunction()

screenlit_layer(base
  SOURCES base/src/image_io.cpp base/src/jpeg_codec.cpp base/src/json_reader.cpp base/src/parse.cpp
          base/src/photo_stack.cpp base/src/plot.cpp base/src/staged_output.cpp
  PRIVATE_DEPS OpenImageIO::OpenImageIO JPEG::JPEG)
# Headers of base that name nlohmann::json (json_reader.h) and threads (parallel.h).
target_link_libraries(screenlit_base PUBLIC Threads::Threads nlohmann_json::nlohmann_json)

screenlit_layer(model
  SOURCES model/src/relightable.cpp model/src/hsh.cpp model/src/hsh_fit.cpp model/src/sampled_region.cpp
          model/src/horizon.cpp model/src/photometric_stereo.cpp model/src/photometric_stereo_batch.cpp model/src/compact.cpp model/src/relight.cpp
          model/src/enhance.cpp model/src/render.cpp model/src/reflectance.cpp
  LAYERS base
  PRIVATE_DEPS Eigen3::Eigen)
# hsh_fit.h (internal) is Eigen's.
target_link_libraries(screenlit_model PUBLIC Eigen3::Eigen)

screenlit_layer(formats
  SOURCES formats/src/rexr_check.cpp formats/src/rexr_write.cpp formats/src/rexr_read.cpp
          formats/src/legacy_io.cpp formats/src/rti.cpp formats/src/ptm.cpp formats/src/relight_web.cpp formats/src/ptm_jpeg.cpp formats/src/compact_basis.cpp
          formats/src/convert.cpp formats/src/pbr_export.cpp
  LAYERS model base
  PRIVATE_DEPS OpenEXR::OpenEXR Eigen3::Eigen JPEG::JPEG)

screenlit_layer(capture
  SOURCES capture/src/capture_config.cpp capture/src/monitor.cpp capture/src/patch_light.cpp
          capture/src/capture_plan.cpp capture/src/light_set.cpp capture/src/light_field.cpp
          capture/src/simulator.cpp capture/src/dome_sim.cpp capture/src/sphere_find.cpp
          capture/src/sphere_lights.cpp capture/src/calibrate.cpp capture/src/graycard.cpp
  LAYERS base
  PRIVATE_DEPS OpenImageIO::OpenImageIO Eigen3::Eigen)

screenlit_layer(fit
  SOURCES fit/src/fit.cpp fit/src/fit_bands.cpp fit/src/fit_plan.cpp fit/src/model_choice.cpp fit/src/height_grid.cpp
          fit/src/cast_shadows.cpp fit/src/normal_integration.cpp fit/src/shape.cpp fit/src/evaluate.cpp
          fit/src/study.cpp fit/src/batch.cpp fit/src/adapt.cpp fit/src/shoot.cpp
  LAYERS formats capture model base
  PRIVATE_DEPS Eigen3::Eigen screenlit_fftw)

screenlit_layer(view
  SOURCES view/src/view_pyramid.cpp view/src/publish.cpp view/src/annotations.cpp view/src/iiif.cpp
  LAYERS formats model base
  PRIVATE_DEPS Eigen3::Eigen)

# Everything, for the command line and the tests.
add_library(screenlit_core INTERFACE)
add_library(screenlit::core ALIAS screenlit_core)
target_link_libraries(screenlit_core INTERFACE screenlit_view screenlit_fit screenlit_capture screenlit_formats
                                               screenlit_model screenlit_base)
