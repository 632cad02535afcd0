find_package(GTest REQUIRED)
find_package(Threads REQUIRED)
file(GLOB FACESKETCH_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
# test_solver_allocations.cpp counts every heap allocation of its process: its own executable.
list(FILTER FACESKETCH_TEST_SOURCES EXCLUDE REGEX "/test_solver_allocations\\.cpp$")
add_executable(facesketch_tests ${FACESKETCH_TEST_SOURCES})
target_link_libraries(facesketch_tests PRIVATE facesketch_core $<$<BOOL:${FACESKETCH_WITH_IMAGEIO}>:facesketch_imageio> GTest::gtest GTest::gtest_main)
target_compile_options(facesketch_tests PRIVATE -Wall -Wextra)
include(GoogleTest)
# FACESKETCH_MODEL: ModelValidation.TheBuiltModelIsValid checks the model setup.sh built.
gtest_discover_tests(facesketch_tests PROPERTIES LABELS cpp
                     ENVIRONMENT "FACESKETCH_MODEL=${PROJECT_BINARY_DIR}/model")

# Heap allocations of the per-request solves (zero after warm-up): the malloc family is wrapped at
# link time (every call in the test and in the static facesketch_core, Eigen's included) and the
# test replaces the global operator new/delete.
add_executable(facesketch_alloc_tests ${CMAKE_CURRENT_SOURCE_DIR}/test_solver_allocations.cpp)
target_link_libraries(facesketch_alloc_tests PRIVATE facesketch_core GTest::gtest GTest::gtest_main
                      Threads::Threads)
target_link_options(facesketch_alloc_tests PRIVATE
                    "LINKER:--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=posix_memalign,--wrap=aligned_alloc")
target_compile_options(facesketch_alloc_tests PRIVATE -Wall -Wextra)
gtest_discover_tests(facesketch_alloc_tests PROPERTIES LABELS cpp)
