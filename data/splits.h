// Scene splits by name. A split is looked up first in DATAROOT/VERSION/splits.json (a dataset's
// own splits, e.g. {"synth_train": [...], "synth_val": [...]} written by pnp_synth), then in the
// official nuScenes lists (configs/splits/nuscenes.json: train, val, test, mini_train, mini_val).
// The scenes of a split that the dataset does not contain are left out (v1.0-mini holds 10 of
// the 850 trainval scenes); a split with none of them, or an unknown name, is an error.
#pragma once

#include <string>
#include <vector>

#include "data/nuscenes.h"

namespace pnp {

// Where the official lists live: $PNP_SPLITS_FILE when set, else the source tree's configs/.
std::string official_splits_file();

// Split name -> scene names, from the dataset's splits.json and the official file.
std::vector<std::string> split_names(const NuScenes& ns);

// The scene rows of a split, in the dataset's scene order.
std::vector<Row> split_scenes(const NuScenes& ns, const std::string& split);

}  // namespace pnp
