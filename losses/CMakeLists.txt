add_library(iic_losses losses.cpp)
target_include_directories(iic_losses PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(iic_losses PUBLIC iic_io opencv_core ${TORCH_LIBRARIES} PRIVATE iic_options)
