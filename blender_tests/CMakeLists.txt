# Blender scenarios (label "blender"), each run by run_scenario.py against the built extension
# zip in a fresh temp folder (user config, scripts and extensions there; the checkout out of
# reach), on every Blender of the matrix:
#   * the bpy wheels of tools/requirements/bpy-*.txt (4.2 LTS, 4.5 LTS, newest 5.x), whose venvs
#     setup.sh lists in build/blender_matrix.txt;
#   * Debian's own `blender` package, --background and (ui_*.py) in a window under Xvfb, where
#     it is 4.2 or newer (Debian 13: 4.3). Debian 12's 3.4 predates extensions: that row is
#     reported as skipped, with the reason, not left out silently.
# A missing matrix or zip fails. test_render_sketches.py tests the checkout's model-building
# renderer (tools/blender), not the extension: it runs on Debian's Blender with the checkout.
set(FACESKETCH_EXTENSION_ZIP ${PROJECT_BINARY_DIR}/facesketch-extension.zip)
set(_matrix ${PROJECT_BINARY_DIR}/blender_matrix.txt)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_matrix})
file(GLOB _scenarios CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_addon_*.py
     ${CMAKE_CURRENT_SOURCE_DIR}/test_extension_*.py)
set(_runner ${FACESKETCH_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/run_scenario.py
    --zip ${FACESKETCH_EXTENSION_ZIP} --wheels ${PROJECT_BINARY_DIR}/wheels)

function(facesketch_blender_scenarios name exe)
  cmake_parse_arguments(ARG "BINARY" "" "" ${ARGN})
  set(_mode "")
  if(ARG_BINARY)
    set(_mode --binary)
  endif()
  foreach(_test ${_scenarios})
    get_filename_component(_scen ${_test} NAME_WE)
    add_test(NAME blender.${name}.${_scen}
             COMMAND ${_runner} --blender ${name} --exe ${exe} ${_mode} ${_test})
    set_tests_properties(blender.${name}.${_scen} PROPERTIES LABELS "blender;blender-${name}"
                         TIMEOUT 600)
  endforeach()
endfunction()

if(EXISTS ${_matrix})
  file(STRINGS ${_matrix} _rows)
  foreach(_row ${_rows})
    string(REPLACE " " ";" _row "${_row}")
    list(GET _row 0 _name)
    list(GET _row 1 _exe)
    facesketch_blender_scenarios(${_name} ${_exe})
  endforeach()
else()
  add_test(NAME blender.matrix_missing
           COMMAND ${CMAKE_COMMAND} -E false)
  set_tests_properties(blender.matrix_missing PROPERTIES LABELS "blender")
  message(WARNING "${_matrix} missing (setup.sh makes the bpy venvs): blender.matrix_missing fails")
endif()

find_program(BLENDER_EXECUTABLE blender)
if(NOT BLENDER_EXECUTABLE)
  add_test(NAME blender.debian.missing COMMAND ${CMAKE_COMMAND} -E false)
  set_tests_properties(blender.debian.missing PROPERTIES LABELS "blender")
  return()
endif()
execute_process(COMMAND ${BLENDER_EXECUTABLE} --version OUTPUT_VARIABLE _bv ERROR_QUIET)
string(REGEX MATCH "Blender ([0-9]+)\\.([0-9]+)" _ "${_bv}")
set(_debian_version "${CMAKE_MATCH_1}.${CMAKE_MATCH_2}")
if(_debian_version VERSION_GREATER_EQUAL 4.2)
  facesketch_blender_scenarios(debian ${BLENDER_EXECUTABLE} BINARY)
  find_program(XVFB_RUN xvfb-run REQUIRED)
  add_test(NAME blender.debian.ui_addon_undo
           COMMAND ${_runner} --blender debian --exe ${BLENDER_EXECUTABLE} --binary --ui
                   ${CMAKE_CURRENT_SOURCE_DIR}/ui_addon_undo.py)
  set_tests_properties(blender.debian.ui_addon_undo PROPERTIES LABELS "blender;blender-debian"
                       TIMEOUT 600)
else()
  add_test(NAME blender.debian.extension
           COMMAND ${CMAKE_COMMAND} -E echo
                   "Debian's Blender is ${_debian_version}: extensions need 4.2+ (Debian 13 has 4.3); skipped")
  set_tests_properties(blender.debian.extension PROPERTIES LABELS "blender" SKIP_REGULAR_EXPRESSION "skipped")
endif()

add_test(NAME blender.debian.test_render_sketches
         COMMAND ${BLENDER_EXECUTABLE} --background --factory-startup --python-exit-code 1
                 --python ${CMAKE_CURRENT_SOURCE_DIR}/test_render_sketches.py)
get_filename_component(_blender_dir ${BLENDER_EXECUTABLE} DIRECTORY)
set_tests_properties(blender.debian.test_render_sketches PROPERTIES
  ENVIRONMENT_MODIFICATION "PATH=path_list_prepend:${_blender_dir}"
  LABELS "blender"
  TIMEOUT 300
  ENVIRONMENT "FACESKETCH_DATA=${FACESKETCH_DATA};PYTHONPATH=${PROJECT_BINARY_DIR}/python;FACESKETCH_MODEL=${PROJECT_BINARY_DIR}/model;PYTHONDONTWRITEBYTECODE=1")
