# data: the nuScenes-format reader, point clouds, BEV voxels, clips and the synthetic world.
# May include autograd/ (tensors) only; it sits beside layers and pnpnet. So far: .pcd.bin point
# clouds, rigid transforms and BEV occupancy voxels (the rest of the data issue is still to come).
add_library(pnp_data pointcloud.cpp voxelize.cpp)
target_include_directories(pnp_data PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pnp_data PUBLIC pnp_autograd)
pnp_apply_options(pnp_data)
