find_package(GTest REQUIRED)
include(GoogleTest)

# LibTorch binaries take a while to start: give test discovery time.
set(IIC_DISCOVERY_TIMEOUT 120)
set(IIC_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared")

# Every test runs on FFTW plans that are the same on every machine with this
# FFTW build (estimate planner, no wisdom: physics/fftw_plan.h), so a bound on
# a chaotic solver's outcome does not move with one machine's measured plans.
set(IIC_TEST_ENVIRONMENT "IIC_FFTW_PLANNER=estimate;ASAN_OPTIONS=detect_leaks=0;UBSAN_OPTIONS=print_stacktrace=1")

# iic_test(name label sources...): label "fast" runs under the sanitizer
# preset too; "slow" (the executable-level tests) only in release.
function(iic_test name label)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE iic_batch iic_recon iic_physics iic_losses iic_net iic_io GTest::gtest_main iic_options)
  target_compile_definitions(${name} PRIVATE
    IIC_BINARY="$<TARGET_FILE:iic>"
    IIC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    IIC_SHARED_DIR="${IIC_SHARED_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT ${IIC_DISCOVERY_TIMEOUT}
                       PROPERTIES TIMEOUT 600 LABELS ${label}
                       ENVIRONMENT "${IIC_TEST_ENVIRONMENT}")
endfunction()

iic_test(test_io fast test_io.cpp)
iic_test(test_imaging_operator fast test_imaging_operator.cpp)
iic_test(test_speckle fast test_speckle.cpp)
iic_test(test_tiff fast test_tiff.cpp)
target_link_libraries(test_tiff PRIVATE TIFF::TIFF)  # an independent writer for tiled pages
iic_test(test_condition fast test_condition.cpp)
iic_test(test_recon fast test_recon.cpp)
iic_test(test_torch fast test_torch.cpp)
iic_test(test_cli slow test_cli.cpp)
add_dependencies(test_cli iic)
iic_test(test_config_reference slow test_config_reference.cpp)
add_dependencies(test_config_reference iic)
iic_test(test_batch slow test_batch.cpp)
add_dependencies(test_batch iic)

# iic batch on a real Slurm: a private single-node cluster runs a job array
# (tests/slurm/slurm_e2e.sh; skipped, exit 77, where Slurm is not installed).
if(NOT IIC_SANITIZE)
  add_test(NAME slurm_e2e COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/slurm/slurm_e2e.sh $<TARGET_FILE:iic>)
  set_tests_properties(slurm_e2e PROPERTIES TIMEOUT 600 LABELS "slow" SKIP_RETURN_CODE 77
                       ENVIRONMENT "${IIC_TEST_ENVIRONMENT}")
endif()

# The Python module's suite (tests/python, Debian's python3-pytest): against
# the CLI's files bit for bit, errors, Ctrl-C. Skipped (exit 77) where pytest
# is not installed.
if(TARGET iic_python)
  add_test(NAME python_module
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/python/run_pytest.sh ${Python_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set_tests_properties(python_module PROPERTIES TIMEOUT 600 LABELS "slow" SKIP_RETURN_CODE 77
                       ENVIRONMENT "${IIC_TEST_ENVIRONMENT};PYTHONPATH=$<TARGET_FILE_DIR:iic_python>;IIC_EXE=$<TARGET_FILE:iic>")
  add_dependencies(iic_python iic)
endif()

# Bounded fuzz runs of the image reader and the config parser (libFuzzer,
# from Debian's clang, which `./setup.sh test` installs). Always registered:
# where clang cannot build a libFuzzer target, run_fuzz.sh says so and the
# test is reported as skipped (exit 77), never silently absent.
if(NOT IIC_SANITIZE)
  foreach(target fuzz_config fuzz_image)
    add_test(NAME ${target}
             COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run_fuzz.sh ${target} ${PROJECT_SOURCE_DIR}
                     ${CMAKE_CURRENT_BINARY_DIR}/fuzz 3000)
    set_tests_properties(${target} PROPERTIES TIMEOUT 300 LABELS "fuzz;slow" SKIP_RETURN_CODE 77)
  endforeach()
endif()
