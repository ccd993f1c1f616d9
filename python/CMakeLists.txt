# `import iic` (docs/python.md): the same libraries as the executable behind
# a pybind11 module, built into build/python/ (PYTHONPATH=build/python).
pybind11_add_module(iic_python MODULE iic_module.cpp)
set_target_properties(iic_python PROPERTIES
  OUTPUT_NAME iic
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/python)
target_include_directories(iic_python PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(iic_python PRIVATE iic_recon iic_physics iic_io yaml-cpp nlohmann_json::nlohmann_json iic_options)
