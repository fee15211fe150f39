# The test suite, mirroring the code folders. Every test goes through pnp_add_test
# (cmake/PnpTesting.cmake) with its labels: unit, gradcheck, reference, slow. A test that takes
# seconds (it writes a synthetic dataset, or trains) is `slow`, so `ctest -L unit` stays a loop to
# run after every edit.
set(A ${CMAKE_CURRENT_SOURCE_DIR}/autograd)
pnp_add_test(NAME test_tensor SOURCES ${A}/test_tensor.cpp LIBS pnp_autograd LABELS unit)
pnp_add_test(NAME test_tape SOURCES ${A}/test_tape.cpp LIBS pnp_autograd LABELS unit)
pnp_add_test(NAME test_ops_values SOURCES ${A}/test_ops_values.cpp LIBS pnp_autograd LABELS unit)
pnp_add_test(NAME test_gemm SOURCES ${A}/test_gemm.cpp LIBS pnp_autograd LABELS unit)
pnp_add_test(NAME test_atomic_file SOURCES ${A}/test_atomic_file.cpp LIBS pnp_autograd LABELS unit)
pnp_add_test(NAME test_profiler SOURCES ${A}/test_profiler.cpp LIBS pnp_autograd LABELS unit)
pnp_add_test(NAME test_channels_last SOURCES ${A}/test_channels_last.cpp LIBS pnp_autograd LABELS unit gradcheck)
pnp_add_test(NAME test_winograd SOURCES ${A}/test_winograd.cpp LIBS pnp_autograd LABELS unit)
pnp_add_test(NAME test_gradcheck_ops SOURCES ${A}/test_gradcheck_ops.cpp LIBS pnp_autograd LABELS gradcheck)
pnp_add_test(NAME test_gradcheck_self SOURCES ${A}/test_gradcheck_self.cpp LIBS pnp_autograd LABELS unit gradcheck)
pnp_add_test(NAME test_reference_torch SOURCES ${A}/test_reference_torch.cpp LIBS pnp_autograd nlohmann_json::nlohmann_json LABELS reference)

set(L ${CMAKE_CURRENT_SOURCE_DIR}/layers)
pnp_add_test(NAME test_modules SOURCES ${L}/test_modules.cpp LIBS pnp_layers LABELS unit)
pnp_add_test(NAME test_layers_gradcheck SOURCES ${L}/test_layers_gradcheck.cpp LIBS pnp_layers LABELS gradcheck)
pnp_add_test(NAME test_layers_reference SOURCES ${L}/test_layers_reference.cpp LIBS pnp_layers nlohmann_json::nlohmann_json LABELS reference)
pnp_add_test(NAME test_checkpoint SOURCES ${L}/test_checkpoint.cpp LIBS pnp_layers LABELS unit)

set(D ${CMAKE_CURRENT_SOURCE_DIR}/data_lib)
pnp_add_test(NAME test_pointcloud SOURCES ${D}/test_pointcloud.cpp LIBS pnp_data LABELS unit)
pnp_add_test(NAME test_voxelize SOURCES ${D}/test_voxelize.cpp LIBS pnp_data LABELS unit)
pnp_add_test(NAME test_json_rows SOURCES ${D}/test_json_rows.cpp LIBS pnp_data LABELS unit)
pnp_add_test(NAME test_synth_dataset SOURCES ${D}/test_synth_dataset.cpp LIBS pnp_data nlohmann_json::nlohmann_json LABELS slow)
pnp_add_test(NAME test_clips SOURCES ${D}/test_clips.cpp LIBS pnp_data LABELS slow)
pnp_add_test(NAME test_labels_over_time SOURCES ${D}/test_labels_over_time.cpp LIBS pnp_data LABELS slow)
pnp_add_test(NAME test_synth_world SOURCES ${D}/test_synth_world.cpp LIBS pnp_data LABELS slow)

set(P ${CMAKE_CURRENT_SOURCE_DIR}/pnpnet)
pnp_add_test(NAME test_box_geometry SOURCES ${P}/test_box_geometry.cpp LIBS pnp_pnpnet LABELS unit)
pnp_add_test(NAME test_tracking SOURCES ${P}/test_tracking.cpp LIBS pnp_pnpnet LABELS unit)
pnp_add_test(NAME test_track_heads SOURCES ${P}/test_track_heads.cpp LIBS pnp_pnpnet LABELS unit gradcheck)
pnp_add_test(NAME test_online_tracker SOURCES ${P}/test_online_tracker.cpp LIBS pnp_pnpnet LABELS unit)
pnp_add_test(NAME test_assignment SOURCES ${P}/test_assignment.cpp LIBS pnp_pnpnet nlohmann_json::nlohmann_json LABELS unit reference)

set(T ${CMAKE_CURRENT_SOURCE_DIR}/train)
pnp_add_test(NAME test_detection_metrics SOURCES ${T}/test_detection_metrics.cpp LIBS pnp_train LABELS unit)
pnp_add_test(NAME test_nusc_eval SOURCES ${T}/test_nusc_eval.cpp LIBS pnp_train LABELS slow)
pnp_add_test(NAME test_nusc_tracking SOURCES ${T}/test_nusc_tracking.cpp LIBS pnp_train LABELS slow)
pnp_add_test(NAME test_tracker_eval SOURCES ${T}/test_tracker_eval.cpp LIBS pnp_train LABELS slow)
pnp_add_test(NAME test_clear_mot SOURCES ${T}/test_clear_mot.cpp LIBS pnp_train LABELS unit)
pnp_add_test(NAME test_hota SOURCES ${T}/test_hota.cpp LIBS pnp_train LABELS unit)
pnp_add_test(NAME test_score_separation SOURCES ${T}/test_score_separation.cpp LIBS pnp_train LABELS unit)
pnp_add_test(NAME test_sot_switches SOURCES ${T}/test_sot_switches.cpp LIBS pnp_train LABELS unit)
pnp_add_test(NAME test_whole_loop SOURCES ${T}/test_whole_loop.cpp LIBS pnp_train LABELS gradcheck)
pnp_add_test(NAME test_ablations SOURCES ${T}/test_ablations.cpp LIBS pnp_train LABELS unit)
pnp_add_test(NAME test_forecast_targets SOURCES ${T}/test_forecast_targets.cpp LIBS pnp_train LABELS unit gradcheck)

# The sources follow .clang-format (checked where clang-format is installed; scripts/setup.sh installs it).
find_program(PNP_CLANG_FORMAT NAMES clang-format clang-format-14)
if(PNP_CLANG_FORMAT)
  add_test(NAME format COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/check_format.sh ${PNP_CLANG_FORMAT})
  set_tests_properties(format PROPERTIES LABELS unit)
endif()

# The command-line tools, end to end (exit codes and messages).
add_test(NAME cli.data_tools COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_data_tools.sh ${CMAKE_BINARY_DIR}/bin)
set_tests_properties(cli.data_tools PROPERTIES LABELS slow)
add_test(NAME cli.track_tools COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_track_tools.sh ${CMAKE_BINARY_DIR}/bin)
set_tests_properties(cli.track_tools PROPERTIES LABELS slow)
pnp_add_test(NAME test_sparse_input SOURCES ${P}/test_sparse_input.cpp LIBS pnp_pnpnet LABELS unit gradcheck)
pnp_add_test(NAME test_backbone SOURCES ${P}/test_backbone.cpp LIBS pnp_pnpnet LABELS unit)
pnp_add_test(NAME test_detection_targets SOURCES ${T}/test_detection_targets.cpp LIBS pnp_train LABELS unit gradcheck)
pnp_add_test(NAME test_detection_training SOURCES ${T}/test_detection_training.cpp LIBS pnp_train LABELS slow)
pnp_add_test(NAME test_config SOURCES ${T}/test_config.cpp LIBS pnp_train LABELS unit)
pnp_add_test(NAME test_trainer SOURCES ${T}/test_trainer.cpp LIBS pnp_train LABELS slow)
pnp_add_test(NAME test_clip_tree SOURCES ${T}/test_clip_tree.cpp LIBS pnp_train LABELS unit)
# pnp_train under mpirun (skipped, saying why, without MPI): needs the built tool. Not in the
# sanitizer build: OpenMPI's own allocations trip LeakSanitizer in every rank (a program of
# MPI_Init and MPI_Finalize alone, built with -fsanitize=address, leaks ~120 kB a rank in OpenMPI 4.1).
if(NOT PNP_SANITIZE)
  pnp_add_test(NAME test_distributed SOURCES ${T}/test_distributed.cpp LIBS pnp_train LABELS slow)
  target_compile_definitions(test_distributed PRIVATE PNP_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
  add_dependencies(test_distributed pnp_train_tool)
endif()
