// HDF5 checkpoints: a model's parameters and buffers under their dotted names, the optimizer's
// state, the training step, the RNG state and the run's config, with a format version. Plain
// HDF5, so h5py reads one with no project code:
//   /                 attrs: format = "pnpnet-cpp checkpoint", format_version = 2, step,
//                            rng_state (uint64 x 4), config (the run's JSON)
//   /model/<name>     one dataset per parameter and buffer (float32 for a float model), each
//                     with HDF5's Fletcher32 checksum (chunked storage; h5py reads it as any
//                     dataset), so a corrupt file is an error at load naming the dataset
//   /optimizer        attrs: type ("adam" | "sgd"), lr, step_count
//   /optimizer/<kind>/<name>   state tensors, e.g. exp_avg/fc0.weight
// Written atomically (autograd/atomic_file.h), so a crash mid-write leaves the previous
// checkpoint intact.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "layers/module.h"
#include "layers/optim.h"

namespace pnp {

constexpr int64_t kCheckpointFormatVersion = 2;  // 2: every dataset checksummed

struct CheckpointMeta {
  int64_t step = 0;
  std::array<uint64_t, 4> rng_state{};
  std::string config_json = "{}";
};

struct CheckpointLoadReport {
  std::vector<std::string> loaded;            // model entries restored
  std::vector<std::string> missing;           // in the model, not in the file
  std::vector<std::string> unexpected;        // in the file, not in the model
  std::vector<std::string> shape_mismatches;  // "name: file [..] vs model [..]"
  bool optimizer_loaded = false;
  std::vector<std::string> optimizer_skipped;  // optimizer state entries that did not fit
  std::string summary() const;                 // one line per skipped entry
};

template <class T>
void save_checkpoint(const std::string& path, Module<T>& model, Optimizer<T>* optimizer, const CheckpointMeta& meta);

// strict: every model entry must be in the file with its shape and nothing else may be there;
// otherwise one error lists every mismatch. Not strict: what matches is loaded and the report
// says what was skipped (e.g. initialising an end-to-end model from a detection-only one).
// The optimizer state is loaded when `optimizer` is given and the file has one of the same type;
// its entries are checked like the model's (skipped and reported when not strict). Everything is
// checked before anything is loaded, so a load that throws leaves the model untouched.
// `modules` (not empty): only the entries under these top-level names ("backbone" covers
// "backbone.*") take part, in the model and in the file; the rest of either is left alone; no
// optimizer may be given then (its state belongs to every parameter).
template <class T>
CheckpointLoadReport load_checkpoint(const std::string& path, Module<T>& model, Optimizer<T>* optimizer, CheckpointMeta* meta,
                                     bool strict = true, const std::vector<std::string>& modules = {});

}  // namespace pnp
