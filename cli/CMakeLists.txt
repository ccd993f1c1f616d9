add_executable(iic
  main.cpp
  common.cpp
  cmd_geometry.cpp
  cmd_recon.cpp
  cmd_rectify.cpp
  cmd_batch.cpp
  cmd_config.cpp
  cmd_run.cpp
  cmd_speckle.cpp
  recon_config.cpp
  run_keys.cpp
  simulation.cpp
)
target_include_directories(iic PRIVATE ${PROJECT_SOURCE_DIR})
# Vector options (--set, --frames, ...) are repeated flags: commas inside a
# value (--set scene.t=[-0.78,0,0.86]) must not split it.
target_compile_definitions(iic PRIVATE "CXXOPTS_VECTOR_DELIMITER='|'"
  # `iic run` without --config runs the bundled default scene from anywhere.
  IIC_DEFAULT_CONFIG="${PROJECT_SOURCE_DIR}/configs/default.yaml")
target_link_libraries(iic PRIVATE iic_batch iic_recon iic_physics iic_losses iic_net iic_io cxxopts::cxxopts PkgConfig::FFTW opencv_imgproc iic_options)
