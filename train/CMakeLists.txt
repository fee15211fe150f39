# train: targets, losses, the trainer, metrics, pnp_train and pnp_eval. May include every other
# library. Its code arrives with the detection issue; until then the target only fixes the
# dependency edge.
add_library(pnp_train INTERFACE)
target_link_libraries(pnp_train INTERFACE pnp_pnpnet)
