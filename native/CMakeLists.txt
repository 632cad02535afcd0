# facesketch_core: every algorithm, numpy-free and file-format-free apart from the model archive
# (Eigen only). facesketch_imageio: image files through OpenImageIO, for the CLI and model building.
file(GLOB_RECURSE FACESKETCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
list(FILTER FACESKETCH_SOURCES EXCLUDE REGEX "/src/io/image_io\\.cpp$")
add_library(facesketch_core STATIC ${FACESKETCH_SOURCES})
target_include_directories(facesketch_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(facesketch_core PUBLIC Eigen3::Eigen)
target_compile_options(facesketch_core PRIVATE -Wall -Wextra -Wpedantic)
target_compile_definitions(facesketch_core PUBLIC EIGEN_MPL2_ONLY)

if(FACESKETCH_WITH_IMAGEIO)
  add_library(facesketch_imageio STATIC ${CMAKE_CURRENT_SOURCE_DIR}/src/io/image_io.cpp)
  target_link_libraries(facesketch_imageio PUBLIC facesketch_core OpenImageIO::OpenImageIO)
  target_compile_options(facesketch_imageio PRIVATE -Wall -Wextra -Wpedantic)
endif()

if(FACESKETCH_BUILD_PYTHON)
  include(${CMAKE_CURRENT_SOURCE_DIR}/python/FaceSketchPython.cmake)
endif()

if(FACESKETCH_BUILD_TESTS)
  add_subdirectory(tests)
endif()

# libFuzzer harnesses (clang++ only; tools/fuzz.sh): -DFACESKETCH_FUZZ=ON
if(FACESKETCH_FUZZ)
  add_subdirectory(fuzz)
endif()
