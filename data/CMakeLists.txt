# data: the nuScenes-format reader, point clouds, BEV voxels, clips and the synthetic world.
# May include autograd/ (tensors) only; it sits beside layers and pnpnet. Its code arrives with
# the data issue; until then the target only fixes the dependency edge.
add_library(pnp_data INTERFACE)
target_link_libraries(pnp_data INTERFACE pnp_autograd)
