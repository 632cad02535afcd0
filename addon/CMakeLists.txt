# pytest suites of the Python layer (label "python"). They use the module built here and the
# model built by `tools/facesketch build-model --out build/model` (setup.sh); with
# FACESKETCH_REQUIRE_MODEL=1 a missing model fails instead of skipping.
file(GLOB FACESKETCH_PYTESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tests/test_*.py)
foreach(_test ${FACESKETCH_PYTESTS})
  get_filename_component(_name ${_test} NAME_WE)
  add_test(NAME python.${_name}
           COMMAND ${FACESKETCH_PYTHON} -m pytest -q -rs -p no:cacheprovider ${_test}
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(python.${_name} PROPERTIES
    LABELS "python"
    ENVIRONMENT "FACESKETCH_DATA=${FACESKETCH_DATA};FACESKETCH_BUILD_DIR=${PROJECT_BINARY_DIR};PYTHONPATH=${PROJECT_BINARY_DIR}/python;FACESKETCH_MODEL=${PROJECT_BINARY_DIR}/model;FACESKETCH_REQUIRE_MODEL=1;PYTHONDONTWRITEBYTECODE=1")
endforeach()
