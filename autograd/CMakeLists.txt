# autograd: tensors, the caching allocator, the tape, Vars, every op and gradcheck.
# Depends on Eigen and OpenMP only; every other library builds on it. Also the progress bar.
add_library(pnp_autograd
  allocator.cpp
  atomic_file.cpp
  gemm_kernel.cpp
  gradcheck.cpp
  profiler.cpp
  progress.cpp
  rng.cpp
  runtime.cpp
  shape.cpp
  tape.cpp
  tensor.cpp
  var.cpp
  ops/conv.cpp
  ops/channels_last.cpp
  ops/conv_f32.cpp
  ops/conv_winograd.cpp
  ops/elementwise.cpp
  ops/index_ops.cpp
  ops/linalg.cpp
  ops/loss.cpp
  ops/nn_ops.cpp
  ops/pool.cpp
  ops/reduce.cpp
  ops/sample.cpp
  ops/shape_ops.cpp)
target_include_directories(pnp_autograd PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pnp_autograd PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)
pnp_apply_options(pnp_autograd)

add_executable(pnp_autograd_demo examples/fit_demo.cpp)
target_link_libraries(pnp_autograd_demo PRIVATE pnp_autograd)
pnp_apply_options(pnp_autograd_demo)
