# Headless Blender scenarios (label "blender"): each script runs in
# blender --background --factory-startup --python-exit-code 1, with a private user-scripts dir.
find_program(BLENDER_EXECUTABLE blender)
if(NOT BLENDER_EXECUTABLE)
  message(WARNING "blender not found: Blender scenarios are not registered")
  return()
endif()
file(GLOB FACESKETCH_BLENDER_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.py)
foreach(_test ${FACESKETCH_BLENDER_TESTS})
  get_filename_component(_name ${_test} NAME_WE)
  add_test(NAME blender.${_name}
           COMMAND ${BLENDER_EXECUTABLE} --background --factory-startup --python-exit-code 1
                   --python ${_test})
  set_tests_properties(blender.${_name} PROPERTIES
    LABELS "blender"
    TIMEOUT 300
    ENVIRONMENT "FACESKETCH_DATA=${FACESKETCH_DATA};PYTHONPATH=${PROJECT_SOURCE_DIR}/addon;FACESKETCH_NATIVE_DIR=${PROJECT_BINARY_DIR}/python;FACESKETCH_MODEL=${PROJECT_BINARY_DIR}/model;BLENDER_USER_SCRIPTS=${PROJECT_BINARY_DIR}/blender_user_scripts;PYTHONDONTWRITEBYTECODE=1")
endforeach()

# UI scenario (ed.undo/redo need a window): a real Blender window under Xvfb.
find_program(XVFB_RUN xvfb-run)
if(XVFB_RUN)
  add_test(NAME blender.ui_addon_undo
           COMMAND ${XVFB_RUN} -a -s "-screen 0 1280x1024x24" ${BLENDER_EXECUTABLE}
                   --factory-startup --python-exit-code 1
                   --python ${CMAKE_CURRENT_SOURCE_DIR}/ui_addon_undo.py)
  set_tests_properties(blender.ui_addon_undo PROPERTIES
    LABELS "blender"
    TIMEOUT 240
    ENVIRONMENT "FACESKETCH_DATA=${FACESKETCH_DATA};PYTHONPATH=${PROJECT_SOURCE_DIR}/addon;FACESKETCH_NATIVE_DIR=${PROJECT_BINARY_DIR}/python;FACESKETCH_MODEL=${PROJECT_BINARY_DIR}/model;BLENDER_USER_SCRIPTS=${PROJECT_BINARY_DIR}/blender_user_scripts;PYTHONDONTWRITEBYTECODE=1")
else()
  message(STATUS "xvfb-run not found: blender.ui_addon_undo is not registered")
endif()
