# pnpnet: the model (backbone, detection header, tracker, forecaster, baselines) and its geometry.
# May include autograd/, layers/ and data/. So far: rotated-box BEV geometry and NMS, exact assignment, the sparse
# input layer, the backbone and detection header, the tracking heads and PnPNet's online loop.
add_library(pnp_pnpnet box_geometry.cpp assignment.cpp tracks.cpp kf_tracker.cpp track_heads.cpp pnpnet.cpp online_tracker.cpp online_tracker_refine.cpp sparse_input.cpp backbone.cpp detection.cpp wo_track.cpp)
target_include_directories(pnp_pnpnet PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pnp_pnpnet PUBLIC pnp_layers pnp_data)
pnp_apply_options(pnp_pnpnet)
