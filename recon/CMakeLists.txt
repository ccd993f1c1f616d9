add_library(iic_recon
  dip.cpp
  hio.cpp
  metrics.cpp
  pipeline.cpp
  trace.cpp
)
target_include_directories(iic_recon PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(iic_recon
  PUBLIC iic_physics iic_losses iic_net iic_io opencv_core
  PRIVATE opencv_imgproc iic_options)
