# layers: modules with named parameters (Linear, MLP, Conv2d, norms, Sequential, LSTM),
# initialisation, optimizers and schedules, HDF5 checkpoints. May include autograd/ only.
find_package(HDF5 REQUIRED COMPONENTS C)

add_library(pnp_layers
  checkpoint.cpp
  conv2d.cpp
  init.cpp
  linear.cpp
  lstm.cpp
  module.cpp
  norm.cpp
  optim.cpp)
target_include_directories(pnp_layers PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pnp_layers PUBLIC pnp_autograd PRIVATE HDF5::HDF5)
pnp_apply_options(pnp_layers)
