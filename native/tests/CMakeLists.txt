find_package(GTest REQUIRED)
file(GLOB FACESKETCH_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(facesketch_tests ${FACESKETCH_TEST_SOURCES})
target_link_libraries(facesketch_tests PRIVATE facesketch_core $<$<BOOL:${FACESKETCH_WITH_IMAGEIO}>:facesketch_imageio> GTest::gtest GTest::gtest_main)
target_compile_options(facesketch_tests PRIVATE -Wall -Wextra)
include(GoogleTest)
# FACESKETCH_MODEL: ModelValidation.TheBuiltModelIsValid checks the model setup.sh built.
gtest_discover_tests(facesketch_tests PROPERTIES LABELS cpp
                     ENVIRONMENT "FACESKETCH_MODEL=${PROJECT_BINARY_DIR}/model")
