# train: targets, losses, the trainer, metrics, pnp_train and pnp_eval. May include every other
# library. So far: the detection metrics (nuScenes AP, BEV-IoU AP) and pnp_eval for results files.
add_library(pnp_train detection_metrics.cpp nusc_eval.cpp detection_targets.cpp)
target_include_directories(pnp_train PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pnp_train PUBLIC pnp_pnpnet nlohmann_json::nlohmann_json)
pnp_apply_options(pnp_train)

add_executable(pnp_eval tools/pnp_eval.cpp)
target_link_libraries(pnp_eval PRIVATE pnp_train)
pnp_apply_options(pnp_eval)
