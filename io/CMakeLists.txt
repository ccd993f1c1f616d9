add_library(iic_io
  atomic_file.cpp
  config.cpp
  config_reference.cpp
  heap_reuse.cpp
  image_io.cpp
  interrupt.cpp
  natural_sort.cpp
  plot.cpp
  progress.cpp
  roi.cpp
  tiff_stack.cpp
)
target_include_directories(iic_io PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(iic_io
  PUBLIC opencv_core yaml-cpp nlohmann_json::nlohmann_json
  PRIVATE opencv_imgcodecs opencv_imgproc TIFF::TIFF iic_options)
