add_library(iic_losses losses.cpp gaussian_blur.cpp fitted_ssim.cpp)
target_include_directories(iic_losses PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(iic_losses PUBLIC iic_io opencv_core ${TORCH_LIBRARIES} PRIVATE iic_options)
# `#pragma omp simd` in the blur's loops (vectorisation hints only; no OpenMP runtime).
target_compile_options(iic_losses PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-fopenmp-simd -fno-math-errno -fno-trapping-math>)
# The blur's clones for wider vectors must round as the plain build does
# (losses/gaussian_blur.cpp): no contraction into fused multiply-adds.
set_source_files_properties(gaussian_blur.cpp PROPERTIES COMPILE_OPTIONS $<$<CXX_COMPILER_ID:GNU,Clang>:-ffp-contract=off>)
