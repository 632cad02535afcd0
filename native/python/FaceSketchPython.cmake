# The Python modules of the runtime package `facesketch` (addon/facesketch):
#   facesketch._core     for FACESKETCH_PYTHON and every FACESKETCH_EXTRA_PYTHONS (one per ABI);
#                        links facesketch_core only, so it depends on glibc, libstdc++, libm and
#                        libgcc_s alone (the wheels and the Blender extension ship it);
#   facesketch._imageio  for FACESKETCH_PYTHON only, with OpenImageIO (the CLI, model building).
# They are built into ${PROJECT_BINARY_DIR}/python/facesketch/, a mirror of the source package
# (symbolic links), so PYTHONPATH=${PROJECT_BINARY_DIR}/python imports the package exactly as
# the installed wheel lays it out.

execute_process(COMMAND ${FACESKETCH_PYTHON} -m pybind11 --cmakedir
                OUTPUT_VARIABLE _pybind11_dir OUTPUT_STRIP_TRAILING_WHITESPACE
                RESULT_VARIABLE _rc)
if(NOT _rc EQUAL 0)
  message(FATAL_ERROR "${FACESKETCH_PYTHON} has no pybind11 (setup.sh installs tools/requirements/dev.txt)")
endif()
set(PYBIND11_NOPYTHON ON)
find_package(pybind11 2.12 CONFIG REQUIRED HINTS ${_pybind11_dir})

set(FACESKETCH_PACKAGE_SOURCE ${PROJECT_SOURCE_DIR}/addon/facesketch)
set(FACESKETCH_PACKAGE_MIRROR ${PROJECT_BINARY_DIR}/python/facesketch)
file(MAKE_DIRECTORY ${FACESKETCH_PACKAGE_MIRROR})
file(GLOB _entries RELATIVE ${FACESKETCH_PACKAGE_SOURCE} CONFIGURE_DEPENDS ${FACESKETCH_PACKAGE_SOURCE}/*)
foreach(_e ${_entries})
  if(NOT _e STREQUAL "__pycache__")
    file(CREATE_LINK ${FACESKETCH_PACKAGE_SOURCE}/${_e} ${FACESKETCH_PACKAGE_MIRROR}/${_e} SYMBOLIC)
  endif()
endforeach()

# Python's include directory and extension suffix of an interpreter.
function(facesketch_python_abi python out_include out_suffix out_tag)
  execute_process(
    COMMAND ${python} -c "import sys, sysconfig; print(sysconfig.get_paths()['include']); print(sysconfig.get_config_var('EXT_SUFFIX')); print(f'cp{sys.version_info[0]}{sys.version_info[1]}')"
    OUTPUT_VARIABLE _out OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _rc)
  if(NOT _rc EQUAL 0)
    message(FATAL_ERROR "${python}: cannot query its include directory")
  endif()
  string(REPLACE "\n" ";" _out "${_out}")
  list(GET _out 0 _inc)
  list(GET _out 1 _suffix)
  list(GET _out 2 _tag)
  if(NOT EXISTS ${_inc}/Python.h)
    message(FATAL_ERROR "${python}: Python.h not found in ${_inc} (install its -dev package)")
  endif()
  set(${out_include} ${_inc} PARENT_SCOPE)
  set(${out_suffix} ${_suffix} PARENT_SCOPE)
  set(${out_tag} ${_tag} PARENT_SCOPE)
endfunction()

# A pybind11 extension module `facesketch.<module>` for one interpreter.
function(facesketch_add_module target module python)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBRARIES" ${ARGN})
  facesketch_python_abi(${python} _inc _suffix _tag)
  add_library(${target} MODULE ${ARG_SOURCES} ${CMAKE_CURRENT_FUNCTION_LIST_DIR}/numpy_image.cpp)
  target_include_directories(${target} PRIVATE ${_inc})
  target_link_libraries(${target} PRIVATE pybind11::headers ${ARG_LIBRARIES})
  # -Wno-maybe-uninitialized: GCC 12 flags pybind11's fixed-size Eigen casters (inside the
  # pybind11 and Eigen headers, inlined here), a known false positive; our code stays -Wall -Wextra.
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wno-maybe-uninitialized)
  # Hidden symbols, no unresolved symbols but Python's own, stripped in release builds.
  target_link_options(${target} PRIVATE -Wl,--exclude-libs,ALL -Wl,-O1 $<$<CONFIG:Release>:-s>)
  set_target_properties(${target} PROPERTIES
    PREFIX "" OUTPUT_NAME ${module} SUFFIX "${_suffix}"
    CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON
    LIBRARY_OUTPUT_DIRECTORY ${FACESKETCH_PACKAGE_MIRROR})
  if(module STREQUAL "_core")
    set_property(GLOBAL APPEND PROPERTY FACESKETCH_CORE_MODULES "${_tag}=$<TARGET_FILE:${target}>")
  endif()
endfunction()

file(GLOB _core_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_LIST_DIR}/core/*.cpp)
set(_pythons ${FACESKETCH_PYTHON} ${FACESKETCH_EXTRA_PYTHONS})
set(FACESKETCH_CORE_TARGETS "")
foreach(_py ${_pythons})
  facesketch_python_abi(${_py} _inc _suffix _tag)
  if(TARGET facesketch_core_${_tag})
    continue()
  endif()
  facesketch_add_module(facesketch_core_${_tag} _core ${_py} SOURCES ${_core_sources}
                        LIBRARIES facesketch_core)
  list(APPEND FACESKETCH_CORE_TARGETS facesketch_core_${_tag})
endforeach()
set(FACESKETCH_CORE_TARGETS ${FACESKETCH_CORE_TARGETS} PARENT_SCOPE)

if(FACESKETCH_WITH_IMAGEIO)
  facesketch_add_module(facesketch_imageio_py _imageio ${FACESKETCH_PYTHON}
                        SOURCES ${CMAKE_CURRENT_LIST_DIR}/imageio/module.cpp
                        LIBRARIES facesketch_imageio)
endif()

# build/python/core_modules.txt: "cp311=/path/_core....so" lines, read by package-addon.
get_property(_mods GLOBAL PROPERTY FACESKETCH_CORE_MODULES)
list(FILTER _mods EXCLUDE REGEX "^$")
string(REPLACE ";" "\n" _mods "${_mods}")
file(GENERATE OUTPUT ${PROJECT_BINARY_DIR}/python/core_modules.txt CONTENT "${_mods}\n")
