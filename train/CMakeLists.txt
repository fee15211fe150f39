# train: targets, losses, the trainer, metrics, pnp_train and pnp_eval. May include every other
# library. So far: detection targets and loss, configs, the detection trainer (pnp_train), the
# detection metrics (nuScenes AP, BEV-IoU AP) and pnp_eval for results files.
add_library(pnp_train detection_metrics.cpp nusc_eval.cpp clear_mot.cpp nusc_tracking.cpp hota.cpp tracking_breakdown.cpp forecast_metrics.cpp detection_targets.cpp forecast_targets.cpp config.cpp plot.cpp clip_steps.cpp track_render.cpp
  trainer.cpp detector_eval.cpp clip_tree.cpp distributed.cpp)
target_include_directories(pnp_train PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pnp_train PUBLIC pnp_pnpnet nlohmann_json::nlohmann_json)
if(PNP_MPI AND MPI_C_FOUND)  # train/distributed.h: the MPI world; without it, one process
  target_link_libraries(pnp_train PUBLIC MPI::MPI_C)
  target_compile_definitions(pnp_train PUBLIC PNP_HAVE_MPI)
endif()
pnp_apply_options(pnp_train)

add_executable(pnp_eval tools/pnp_eval.cpp)
target_link_libraries(pnp_eval PRIVATE pnp_train)
pnp_apply_options(pnp_eval)

add_executable(pnp_train_tool tools/pnp_train.cpp)
set_target_properties(pnp_train_tool PROPERTIES OUTPUT_NAME pnp_train)
target_link_libraries(pnp_train_tool PRIVATE pnp_train)
pnp_apply_options(pnp_train_tool)

add_executable(pnp_track tools/pnp_track.cpp)
target_link_libraries(pnp_track PRIVATE pnp_train)
pnp_apply_options(pnp_track)

add_executable(pnp_plot tools/pnp_plot.cpp)
target_link_libraries(pnp_plot PRIVATE pnp_train)
pnp_apply_options(pnp_plot)
