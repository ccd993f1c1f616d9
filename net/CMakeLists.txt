add_library(iic_net unet.cpp onednn_conv.cpp instance_norm_act.cpp max_pool2.cpp)
target_include_directories(iic_net PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(iic_net PUBLIC iic_io ${TORCH_LIBRARIES} PRIVATE iic_options iic_dnnl)
# `#pragma omp simd` in the fused norm's loops (vectorisation hints only; no OpenMP runtime).
target_compile_options(iic_net PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-fopenmp-simd -fno-math-errno -fno-trapping-math>)
# The norm's clones for wider vectors must round as the plain build does
# (net/instance_norm_act.cpp): no contraction into fused multiply-adds.
set_source_files_properties(instance_norm_act.cpp PROPERTIES COMPILE_OPTIONS $<$<CXX_COMPILER_ID:GNU,Clang>:-ffp-contract=off>)
