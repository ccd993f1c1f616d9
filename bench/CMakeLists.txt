add_executable(iic_bench bench_main.cpp profile_scope.cpp)
target_include_directories(iic_bench PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(iic_bench PRIVATE iic_recon iic_physics ${TORCH_LIBRARIES} iic_options)
