add_executable(iic_bench bench_main.cpp)
target_link_libraries(iic_bench PRIVATE iic_recon iic_physics iic_options)
