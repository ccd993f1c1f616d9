find_package(GTest REQUIRED)
include(GoogleTest)

# LibTorch binaries take a while to start: give test discovery time.
set(IIC_DISCOVERY_TIMEOUT 120)
set(IIC_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared")

# iic_test(name label sources...): label "fast" runs under the sanitizer
# preset too; "slow" (the executable-level tests) only in release.
function(iic_test name label)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE iic_recon iic_physics iic_losses iic_net iic_io GTest::gtest_main iic_options)
  target_compile_definitions(${name} PRIVATE
    IIC_BINARY="$<TARGET_FILE:iic>"
    IIC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    IIC_SHARED_DIR="${IIC_SHARED_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT ${IIC_DISCOVERY_TIMEOUT}
                       PROPERTIES TIMEOUT 600 LABELS ${label}
                       ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0;UBSAN_OPTIONS=print_stacktrace=1")
endfunction()

iic_test(test_io fast test_io.cpp)
iic_test(test_imaging_operator fast test_imaging_operator.cpp)
iic_test(test_speckle fast test_speckle.cpp)
iic_test(test_condition fast test_condition.cpp)
iic_test(test_recon fast test_recon.cpp)
iic_test(test_torch fast test_torch.cpp)
iic_test(test_cli slow test_cli.cpp)
add_dependencies(test_cli iic)

# Bounded fuzz runs of the image reader and the config parser (libFuzzer,
# from Debian's clang), only where clang can build a libFuzzer target.
find_program(IIC_CLANGXX clang++)
if(IIC_CLANGXX AND NOT IIC_SANITIZE)
  set(_probe "${CMAKE_CURRENT_BINARY_DIR}/fuzz_probe.cpp")
  file(WRITE "${_probe}" "#include <cstddef>\n#include <cstdint>\nextern \"C\" int LLVMFuzzerTestOneInput(const uint8_t*, size_t) { return 0; }\n")
  execute_process(COMMAND ${IIC_CLANGXX} -fsanitize=fuzzer "${_probe}" -o "${CMAKE_CURRENT_BINARY_DIR}/fuzz_probe"
                  RESULT_VARIABLE _fuzz_rc OUTPUT_QUIET ERROR_QUIET)
  if(_fuzz_rc EQUAL 0)
    foreach(target fuzz_config fuzz_image)
      add_test(NAME ${target}
               COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run_fuzz.sh ${target} ${PROJECT_SOURCE_DIR}
                       ${CMAKE_CURRENT_BINARY_DIR}/fuzz 3000)
      set_tests_properties(${target} PROPERTIES TIMEOUT 300 LABELS "fuzz;slow")
    endforeach()
  else()
    message(STATUS "clang++ cannot build libFuzzer targets: fuzz tests skipped")
  endif()
else()
  message(STATUS "clang++ not found (or sanitizer build): fuzz tests skipped")
endif()
