# layers: modules with named parameters (Linear, MLP, Conv2d, norms, LSTM), optimizers and
# checkpoints. May include autograd/ only. Its code arrives with the layers issue; until then
# the target only fixes the dependency edge.
add_library(pnp_layers INTERFACE)
target_link_libraries(pnp_layers INTERFACE pnp_autograd)
