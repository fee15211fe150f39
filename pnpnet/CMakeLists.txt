# pnpnet: the model (backbone, detection header, tracker, forecaster, baselines). May include
# autograd/, layers/ and data/. Its code arrives with the detection and tracking issues; until
# then the target only fixes the dependency edge.
add_library(pnp_pnpnet INTERFACE)
target_link_libraries(pnp_pnpnet INTERFACE pnp_layers pnp_data)
