cmake_minimum_required(VERSION 3.22)
project(iic VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

option(IIC_BUILD_TESTS "Build the test suite" ON)
option(IIC_BUILD_BENCH "Build the benchmarks" ON)
option(IIC_SANITIZE "Build with ASan and UBSan" OFF)
option(IIC_BUILD_PYTHON "Build the Python module (import iic; needs pybind11-dev, python3-dev)" ON)

find_package(Torch REQUIRED)
# oneDNN, which LibTorch itself links, called directly for the U-Net's
# convolutions. Found by its header and library rather than Debian's
# dnnl-config.cmake, which requires OpenCL (its GPU runtime) for a CPU-only use.
find_path(DNNL_INCLUDE_DIR oneapi/dnnl/dnnl.hpp REQUIRED)
find_library(DNNL_LIBRARY NAMES dnnl REQUIRED)
add_library(iic_dnnl INTERFACE)
target_include_directories(iic_dnnl SYSTEM INTERFACE ${DNNL_INCLUDE_DIR})
target_link_libraries(iic_dnnl INTERFACE ${DNNL_LIBRARY})
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(cxxopts REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)
find_package(TIFF REQUIRED)  # libtiff: camera stacks page by page, BigTIFF (io/tiff_stack.h)
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW REQUIRED IMPORTED_TARGET fftw3 fftw3f)

# Warnings and sanitizers go on an interface target every iic target links,
# not on global flags, so third-party code is untouched.
add_library(iic_options INTERFACE)
target_compile_options(iic_options INTERFACE -Wall -Wextra)
if(IIC_SANITIZE)
  target_compile_options(iic_options INTERFACE -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  target_link_options(iic_options INTERFACE -fsanitize=address,undefined)
endif()
target_compile_definitions(iic_options INTERFACE IIC_VERSION="${PROJECT_VERSION}")

if(IIC_BUILD_PYTHON)
  # The libraries go into the Python module (a shared object) as well as the
  # executable: position-independent code (no measurable cost on x86-64).
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
endif()
add_subdirectory(io)
add_subdirectory(physics)
add_subdirectory(losses)
add_subdirectory(net)
add_subdirectory(recon)
add_subdirectory(batch)
add_subdirectory(cli)
if(IIC_BUILD_PYTHON)
  # Debian's interpreter, for which Debian's pybind11 and python3-numpy are
  # built (a pyenv or conda python3 earlier on PATH has neither).
  if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python_EXECUTABLE /usr/bin/python3)
  endif()
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 CONFIG REQUIRED)
  add_subdirectory(python)
endif()

if(IIC_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(IIC_BUILD_BENCH)
  add_subdirectory(bench)
endif()
