# libFuzzer harnesses (clang only), not part of the default build or CTest. tools/fuzz.sh
# configures them: -DFACESKETCH_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++ (Debian: clang and
# libclang-rt-14-dev). Every target runs with AddressSanitizer + UndefinedBehaviorSanitizer and
# Eigen's index assertions on (an out-of-range access aborts, a finding, instead of reading
# garbage). Seed corpora: corpus/<target>/, written by make_fuzz_corpus.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "FACESKETCH_FUZZ needs clang++ (libFuzzer): configure with "
                      "-DCMAKE_CXX_COMPILER=clang++")
endif()

set(_sanitizers -fsanitize=address,undefined,float-cast-overflow -fno-sanitize-recover=all)
# The core again, instrumented for coverage and the sanitizers (FACESKETCH_SOURCES: ../).
add_library(facesketch_core_fuzz STATIC ${FACESKETCH_SOURCES})
target_include_directories(facesketch_core_fuzz PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/../include
                           ${CMAKE_CURRENT_SOURCE_DIR}/../tests ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(facesketch_core_fuzz PUBLIC Eigen3::Eigen)
target_compile_definitions(facesketch_core_fuzz PUBLIC EIGEN_MPL2_ONLY)
target_compile_options(facesketch_core_fuzz PUBLIC ${_sanitizers} -fsanitize=fuzzer-no-link
                       -fno-omit-frame-pointer -g -UNDEBUG -Wall -Wextra -Wpedantic)
target_link_options(facesketch_core_fuzz PUBLIC ${_sanitizers})
# Comparison tracing guides the fuzzer through the loader's and the PNG code's checks; in the
# numeric code it only slows the hot loops (Eigen's index assertions) by 3x, so it is off there.
file(GLOB _numeric_sources ${CMAKE_CURRENT_SOURCE_DIR}/../src/landmarks/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/../src/surface/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/../src/texture/*.cpp)
set_source_files_properties(${_numeric_sources} PROPERTIES COMPILE_OPTIONS
                            -fno-sanitize-coverage=trace-cmp)

foreach(_target fuzz_model_loader fuzz_png_unfilter fuzz_detector_image)
  add_executable(${_target} ${_target}.cpp)
  target_link_libraries(${_target} PRIVATE facesketch_core_fuzz)
  target_link_options(${_target} PRIVATE -fsanitize=fuzzer)
endforeach()

# The seed corpus writer (tools/fuzz.sh --update-corpus), on the same instrumented core.
add_executable(make_fuzz_corpus make_fuzz_corpus.cpp)
target_link_libraries(make_fuzz_corpus PRIVATE facesketch_core_fuzz)
