# screenlit OCIO glue: the only part that includes OpenColorIO's headers.
add_library(screenlit_ocio STATIC src/ocio.cpp)
add_library(screenlit::ocio ALIAS screenlit_ocio)
target_include_directories(screenlit_ocio PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
set_target_properties(screenlit_ocio PROPERTIES POSITION_INDEPENDENT_CODE ON
                      CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
target_link_libraries(screenlit_ocio PUBLIC screenlit::core PRIVATE OpenColorIO::OpenColorIO nlohmann_json::nlohmann_json screenlit_warnings)
