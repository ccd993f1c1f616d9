add_library(iic_recon
  dip.cpp
  ensemble_members.cpp
  ensemble_stop.cpp
  fused_adam.cpp
  gaussian_noise.cpp
  hio.cpp
  metrics.cpp
  torus.cpp
  pipeline.cpp
  trace.cpp
)
target_include_directories(iic_recon PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(iic_recon
  PUBLIC iic_physics iic_losses iic_net iic_io opencv_core
  PRIVATE opencv_imgproc iic_options)
# `#pragma omp simd` in the HIO loops (vectorisation hints only; no OpenMP
# runtime); no errno from sqrt and no trapping compares, either of which
# keeps those loops scalar (nothing here reads errno or FP exceptions).
target_compile_options(iic_recon PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-fopenmp-simd -fno-math-errno -fno-trapping-math>)
# The fused Adam's and the input noise's clones for wider vectors must round
# as the plain build does (recon/fused_adam.cpp, recon/gaussian_noise.cpp):
# no contraction into fused multiply-adds.
set_source_files_properties(fused_adam.cpp gaussian_noise.cpp PROPERTIES COMPILE_OPTIONS $<$<CXX_COMPILER_ID:GNU,Clang>:-ffp-contract=off>)
