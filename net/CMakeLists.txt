add_library(iic_net unet.cpp)
target_include_directories(iic_net PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(iic_net PUBLIC iic_io ${TORCH_LIBRARIES} PRIVATE iic_options)
