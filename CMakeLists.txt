cmake_minimum_required(VERSION 3.18)
project(FaceSketch VERSION 0.4.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(FACESKETCH_BUILD_TESTS "Build the GoogleTest suite and register all tests in CTest" ON)
option(FACESKETCH_BUILD_PYTHON "Build the Python modules (_core for every FACESKETCH_PYTHONS, _imageio)" ON)
option(FACESKETCH_WITH_IMAGEIO "Build facesketch._imageio (OpenImageIO: JPEG/TIFF/... for the CLI)" ON)

# Python: FACESKETCH_PYTHON runs the command line and the tests (a venv with the pinned packages
# of tools/requirements/dev.txt, made by setup.sh). _core is built for it and for every other
# interpreter in FACESKETCH_EXTRA_PYTHONS (only its headers are needed), one wheel per ABI.
if(NOT FACESKETCH_PYTHON)
  find_program(FACESKETCH_PYTHON NAMES python3.11 python3 REQUIRED)
endif()
set(FACESKETCH_EXTRA_PYTHONS "" CACHE STRING "More interpreters to build facesketch._core for (;-list)")
set(Python_EXECUTABLE ${FACESKETCH_PYTHON})

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
if(FACESKETCH_WITH_IMAGEIO)
  find_package(OpenImageIO CONFIG REQUIRED)
  # Debian's OpenImageIO config lists /usr/include/opencv4, which does not exist without OpenCV.
  foreach(_tgt OpenImageIO::OpenImageIO OpenImageIO::OpenImageIO_Util)
    if(TARGET ${_tgt})
      get_target_property(_inc ${_tgt} INTERFACE_INCLUDE_DIRECTORIES)
      if(_inc)
        list(FILTER _inc EXCLUDE REGEX "opencv4")
        set_target_properties(${_tgt} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_inc}")
      endif()
    endif()
  endforeach()
endif()

# The open data the dataset is built from (read by the tests that rebuild parts of it).
set(FACESKETCH_DATA "$ENV{FACESKETCH_DATA}" CACHE PATH "Open data directory (MakeHuman, ICT-FaceKit)")
if(NOT FACESKETCH_DATA)
  get_filename_component(FACESKETCH_DATA "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
endif()

enable_testing()
add_subdirectory(native)

if(FACESKETCH_BUILD_TESTS)
  add_subdirectory(addon)
  add_subdirectory(blender_tests)
endif()
