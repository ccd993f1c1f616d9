add_library(iic_physics
  autocorr.cpp
  condition.cpp
  drawn_objects.cpp
  fftw_plan.cpp
  geometry_json.cpp
  frontend.cpp
  glint.cpp
  glyphs.cpp
  imaging_operator.cpp
  predict.cpp
  rectify.cpp
  scene.cpp
  simulator.cpp
)
target_include_directories(iic_physics PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(iic_physics
  PUBLIC iic_io opencv_core Eigen3::Eigen PkgConfig::FFTW Threads::Threads nlohmann_json::nlohmann_json
  PRIVATE opencv_imgproc iic_options)
