add_executable(iic
  main.cpp
  common.cpp
  cmd_geometry.cpp
  cmd_recon.cpp
  cmd_run.cpp
  cmd_speckle.cpp
  recon_config.cpp
  simulation.cpp
)
target_include_directories(iic PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(iic PRIVATE iic_recon iic_physics iic_losses iic_net iic_io cxxopts::cxxopts PkgConfig::FFTW iic_options)
