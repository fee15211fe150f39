# Google Benchmark cases. Build in Release (optionally -DPNP_NATIVE=ON) and run
# build/bin/pnp_bench; scripts/bench_vs_torch.py runs the same shapes in PyTorch beside ours.
add_executable(pnp_bench bench_allocator.cpp bench_gemm.cpp bench_conv.cpp bench_layers.cpp bench_data.cpp
  bench_sparse_input.cpp bench_backbone.cpp bench_assignment.cpp bench_track_heads.cpp bench_online_frame.cpp bench_configs.cpp)
target_link_libraries(pnp_bench PRIVATE pnp_train benchmark::benchmark benchmark::benchmark_main)
# The model benchmarks read their configs from configs/ (bench_configs.h).
target_compile_definitions(pnp_bench PRIVATE PNP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
pnp_apply_options(pnp_bench)
