find_package(GTest REQUIRED)
include(GoogleTest)

# LibTorch binaries take a while to start: give test discovery time.
set(IIC_DISCOVERY_TIMEOUT 120)
set(IIC_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared")

function(iic_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE iic_recon iic_physics iic_losses iic_net iic_io GTest::gtest_main iic_options)
  target_compile_definitions(${name} PRIVATE
    IIC_BINARY="$<TARGET_FILE:iic>"
    IIC_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    IIC_SHARED_DIR="${IIC_SHARED_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT ${IIC_DISCOVERY_TIMEOUT} PROPERTIES TIMEOUT 600)
endfunction()

iic_test(test_io test_io.cpp)
iic_test(test_imaging_operator test_imaging_operator.cpp)
iic_test(test_speckle test_speckle.cpp)
iic_test(test_condition test_condition.cpp)
iic_test(test_recon test_recon.cpp)
iic_test(test_torch test_torch.cpp)
iic_test(test_cli test_cli.cpp)
add_dependencies(test_cli iic)
