cmake_minimum_required(VERSION 3.18)
project(FaceSketch VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(FACESKETCH_BUILD_TESTS "Build the GoogleTest suite and register all tests in CTest" ON)
option(FACESKETCH_BUILD_PYTHON "Build the pybind11 module" ON)

# Python: Debian's interpreter, which has numpy (pyenv's shim on PATH does not).
set(PYBIND11_FINDPYTHON ON)
if(NOT Python_EXECUTABLE)
  set(Python_EXECUTABLE /usr/bin/python3.11 CACHE FILEPATH "Python used for the module and the tests")
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMesh CONFIG REQUIRED)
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

# The open data the dataset is built from (read by the tests that rebuild parts of it).
set(FACESKETCH_DATA "$ENV{FACESKETCH_DATA}" CACHE PATH "Open data directory (MakeHuman, ICT-FaceKit)")
if(NOT FACESKETCH_DATA)
  get_filename_component(FACESKETCH_DATA "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
endif()

enable_testing()
add_subdirectory(native)

# The bpy-free Python layer's pytest suites, one CTest test per file.
if(FACESKETCH_BUILD_TESTS)
  add_subdirectory(addon)
endif()
if(FACESKETCH_BUILD_TESTS)
  add_subdirectory(blender_tests)
endif()
