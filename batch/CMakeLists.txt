add_library(iic_batch
  claim.cpp
  collect.cpp
  item_folder.cpp
  manifest.cpp
  runner.cpp
  shard.cpp
)
target_include_directories(iic_batch PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(iic_batch
  PUBLIC iic_io yaml-cpp nlohmann_json::nlohmann_json
  PRIVATE iic_recon opencv_core opencv_imgcodecs opencv_imgproc iic_options)
