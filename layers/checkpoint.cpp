// HDF5 checkpoints; layout and guarantees in checkpoint.h.
#include "layers/checkpoint.h"

#include <hdf5.h>
#include <unistd.h>

#include <cstdio>
#include <map>
#include <optional>
#include <sstream>
#include <type_traits>

#include "autograd/atomic_file.h"
#include "autograd/error.h"

namespace pnp {

namespace {

// HDF5 handles closed on scope exit; HDF5's own error printing is off (we throw instead).
struct Handle {
  hid_t id;
  herr_t (*close)(hid_t);
  Handle(hid_t h, herr_t (*c)(hid_t)) : id(h), close(c) {}
  ~Handle() {
    if (id >= 0) close(id);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  operator hid_t() const { return id; }
};

void quiet_hdf5() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

void check(bool ok, const std::string& path, const std::string& what) { PNP_CHECK(ok, "checkpoint ", path, ": ", what); }

template <class T>
hid_t native_type() {
  return std::is_same_v<T, float> ? H5T_NATIVE_FLOAT : H5T_NATIVE_DOUBLE;
}

void write_string_attr(hid_t obj, const char* name, const std::string& value, const std::string& path) {
  Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type, value.size() + 1);
  H5Tset_strpad(type, H5T_STR_NULLTERM);
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  check(attr >= 0 && H5Awrite(attr, type, value.c_str()) >= 0, path, std::string("cannot write attribute ") + name);
}

std::string read_string_attr(hid_t obj, const char* name, const std::string& path) {
  check(H5Aexists(obj, name) > 0, path, std::string("attribute ") + name + " is missing");
  Handle attr(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  Handle type(H5Aget_type(attr), H5Tclose);
  check(H5Tget_class(type) == H5T_STRING, path, std::string("attribute ") + name + " is not a string");
  if (H5Tis_variable_str(type) > 0) {  // written by h5py, say
    char* value = nullptr;
    Handle mem(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mem, H5T_VARIABLE);
    check(H5Aread(attr, mem, &value) >= 0, path, std::string("cannot read attribute ") + name);
    std::string out = value ? value : "";
    H5free_memory(value);
    return out;
  }
  std::string out(H5Tget_size(type), '\0');
  check(H5Aread(attr, type, out.data()) >= 0, path, std::string("cannot read attribute ") + name);
  out.resize(out.find('\0') == std::string::npos ? out.size() : out.find('\0'));
  return out;
}

template <class V>
void write_scalar_attr(hid_t obj, const char* name, hid_t type, V value, const std::string& path) {
  Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  Handle attr(H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  check(attr >= 0 && H5Awrite(attr, type, &value) >= 0, path, std::string("cannot write attribute ") + name);
}

template <class V>
V read_scalar_attr(hid_t obj, const char* name, hid_t type, const std::string& path) {
  check(H5Aexists(obj, name) > 0, path, std::string("attribute ") + name + " is missing");
  Handle attr(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  Handle space(H5Aget_space(attr), H5Sclose);
  check(H5Sget_simple_extent_npoints(space) == 1, path, std::string("attribute ") + name + " is not a scalar");
  V value{};
  check(H5Aread(attr, type, &value) >= 0, path, std::string("cannot read attribute ") + name);
  return value;
}

// A tensor as a dataset with HDF5's Fletcher32 checksum, which needs chunked storage: one chunk
// of whole rows up to ~1 MiB (a rank-0 tensor is stored as shape [1] with attribute "scalar",
// since HDF5 cannot chunk a scalar). An empty tensor has no bytes to check and stays contiguous.
template <class T>
void write_tensor(hid_t group, const std::string& name, const Tensor<T>& t, const std::string& path) {
  const bool scalar = t.dim() == 0;
  std::vector<hsize_t> dims = scalar ? std::vector<hsize_t>{1} : std::vector<hsize_t>(t.shape().begin(), t.shape().end());
  Handle space(H5Screate_simple(int(dims.size()), dims.data(), nullptr), H5Sclose);
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl, 1);
  Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  if (t.numel() > 0) {
    std::vector<hsize_t> chunk = dims;
    const hsize_t row_bytes = hsize_t(sizeof(T)) * (hsize_t(t.numel()) / dims[0]);
    chunk[0] = std::max<hsize_t>(1, std::min<hsize_t>(dims[0], (hsize_t(1) << 20) / std::max<hsize_t>(1, row_bytes)));
    check(H5Pset_chunk(dcpl, int(chunk.size()), chunk.data()) >= 0 && H5Pset_fletcher32(dcpl) >= 0, path,
          "cannot set the checksum filter of dataset " + name);
  }
  Handle ds(H5Dcreate2(group, name.c_str(), native_type<T>(), space, lcpl, dcpl, H5P_DEFAULT), H5Dclose);
  check(ds >= 0, path, "cannot create dataset " + name);
  if (scalar) write_scalar_attr<int32_t>(ds, "scalar", H5T_NATIVE_INT32, 1, path);
  if (t.numel() > 0)
    check(H5Dwrite(ds, native_type<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, t.data()) >= 0, path, "cannot write dataset " + name);
}

Shape dataset_shape(hid_t group, const std::string& name) {
  Handle ds(H5Dopen2(group, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (H5Aexists(ds, "scalar") > 0) return Shape{};
  Handle space(H5Dget_space(ds), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space);
  std::vector<hsize_t> dims(size_t(std::max(rank, 0)));
  if (rank > 0) H5Sget_simple_extent_dims(space, dims.data(), nullptr);
  return Shape(dims.begin(), dims.end());
}

bool has_checksum(hid_t ds) {
  Handle dcpl(H5Dget_create_plist(ds), H5Pclose);
  const int filters = H5Pget_nfilters(dcpl);
  for (int i = 0; i < filters; ++i) {
    unsigned flags = 0;
    size_t values = 0;
    if (H5Pget_filter2(dcpl, unsigned(i), &flags, &values, nullptr, 0, nullptr, nullptr) == H5Z_FILTER_FLETCHER32) return true;
  }
  return false;
}

template <class T>
Tensor<T> read_tensor(hid_t group, const std::string& name, const std::string& path) {
  Handle ds(H5Dopen2(group, name.c_str(), H5P_DEFAULT), H5Dclose);
  check(ds >= 0, path, "cannot open dataset " + name);
  Tensor<T> t = Tensor<T>::empty(dataset_shape(group, name));
  if (t.numel() == 0) return t;
  check(has_checksum(ds), path, "dataset " + name + " has no checksum (written by an older version; re-save it with this one)");
  check(H5Dread(ds, native_type<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, t.data()) >= 0, path,
        "dataset " + name + " fails its checksum: the file is corrupt (copy it again, or use an earlier checkpoint)");
  return t;
}

// Names of the datasets below a group, as paths relative to it ("exp_avg/fc0.weight").
std::vector<std::string> dataset_names(hid_t group) {
  std::vector<std::string> names;
#if H5_VERSION_GE(1, 12, 0)
  H5Ovisit3(
      group, H5_INDEX_NAME, H5_ITER_INC,
      [](hid_t, const char* name, const H5O_info2_t* info, void* out) -> herr_t {
        if (info->type == H5O_TYPE_DATASET) static_cast<std::vector<std::string>*>(out)->push_back(name);
        return 0;
      },
      &names, H5O_INFO_BASIC);
#else
  H5Ovisit2(
      group, H5_INDEX_NAME, H5_ITER_INC,
      [](hid_t, const char* name, const H5O_info_t* info, void* out) -> herr_t {
        if (info->type == H5O_TYPE_DATASET) static_cast<std::vector<std::string>*>(out)->push_back(name);
        return 0;
      },
      &names, H5O_INFO_BASIC);
#endif
  return names;
}

}  // namespace

std::string CheckpointLoadReport::summary() const {
  std::ostringstream out;
  for (const auto& n : optimizer_skipped) out << "optimizer state skipped: " << n << '\n';
  for (const auto& n : missing) out << "missing from the file (left as initialised): " << n << '\n';
  for (const auto& n : unexpected) out << "in the file but not in the model (skipped): " << n << '\n';
  for (const auto& n : shape_mismatches) out << "shape mismatch (skipped): " << n << '\n';
  return out.str();
}

template <class T>
void save_checkpoint(const std::string& path, Module<T>& model, Optimizer<T>* optimizer, const CheckpointMeta& meta) {
  quiet_hdf5();
  AtomicFile atomic(path);
  const std::string& tmp = atomic.temp_path();
  {
    Handle file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
    // (closed explicitly below, so a failing close is an error and not a silent bad file)
    check(file >= 0, path, "cannot create its temporary file " + tmp + " (does the directory exist and is it writable?)");
    write_string_attr(file, "format", "pnpnet-cpp checkpoint", path);
    write_scalar_attr<int64_t>(file, "format_version", H5T_NATIVE_INT64, kCheckpointFormatVersion, path);
    write_scalar_attr<int64_t>(file, "step", H5T_NATIVE_INT64, meta.step, path);
    {
      const hsize_t four = 4;
      Handle space(H5Screate_simple(1, &four, nullptr), H5Sclose);
      Handle attr(H5Acreate2(file, "rng_state", H5T_NATIVE_UINT64, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
      check(attr >= 0 && H5Awrite(attr, H5T_NATIVE_UINT64, meta.rng_state.data()) >= 0, path, "cannot write rng_state");
    }
    write_string_attr(file, "config", meta.config_json, path);
    Handle model_group(H5Gcreate2(file, "model", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    for (auto& [name, p] : model.named_parameters()) write_tensor(model_group, name, p->value(), path);
    for (auto& [name, b] : model.named_buffers()) write_tensor(model_group, name, *b, path);
    if (optimizer) {
      Handle opt_group(H5Gcreate2(file, "optimizer", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
      write_string_attr(opt_group, "type", optimizer->type(), path);
      write_scalar_attr<double>(opt_group, "lr", H5T_NATIVE_DOUBLE, optimizer->lr(), path);
      write_scalar_attr<int64_t>(opt_group, "step_count", H5T_NATIVE_INT64, optimizer->step_count(), path);
      for (auto& [key, t] : optimizer->named_state()) write_tensor(opt_group, key, *t, path);
    }
    check(H5Fflush(file, H5F_SCOPE_GLOBAL) >= 0, path, "cannot flush");
    const hid_t id = file.id;
    file.id = -1;
    check(H5Fclose(id) >= 0, path, "cannot close (disk full?)");
  }
  atomic.commit();
}

template <class T>
CheckpointLoadReport load_checkpoint(const std::string& path, Module<T>& model, Optimizer<T>* optimizer, CheckpointMeta* meta, bool strict,
                                     const std::vector<std::string>& modules) {
  check(modules.empty() || !optimizer, path, "a load of some modules alone takes no optimizer state (give no optimizer)");
  auto selected = [&](const std::string& name) {
    if (modules.empty()) return true;
    for (const std::string& m : modules)
      if (name.rfind(m + ".", 0) == 0) return true;
    return false;
  };
  quiet_hdf5();
  check(::access(path.c_str(), R_OK) == 0, path, "not found or not readable");
  check(H5Fis_hdf5(path.c_str()) > 0, path, "is not an HDF5 file (truncated, or not a checkpoint)");
  Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  check(file >= 0, path, "cannot open");
  check(read_string_attr(file, "format", path) == "pnpnet-cpp checkpoint", path, "not a pnpnet-cpp checkpoint");
  const int64_t version = read_scalar_attr<int64_t>(file, "format_version", H5T_NATIVE_INT64, path);
  check(version == kCheckpointFormatVersion, path,
        "format version " + std::to_string(version) + ", this build reads version " + std::to_string(kCheckpointFormatVersion));
  if (meta) {
    meta->step = read_scalar_attr<int64_t>(file, "step", H5T_NATIVE_INT64, path);
    check(H5Aexists(file, "rng_state") > 0, path, "attribute rng_state is missing");
    Handle attr(H5Aopen(file, "rng_state", H5P_DEFAULT), H5Aclose);
    Handle space(H5Aget_space(attr), H5Sclose);
    check(H5Sget_simple_extent_npoints(space) == 4, path, "attribute rng_state does not hold 4 values");
    check(H5Aread(attr, H5T_NATIVE_UINT64, meta->rng_state.data()) >= 0, path, "cannot read rng_state");
    meta->config_json = read_string_attr(file, "config", path);
  }
  check(H5Lexists(file, "model", H5P_DEFAULT) > 0, path, "has no /model group");
  Handle model_group(H5Gopen2(file, "model", H5P_DEFAULT), H5Gclose);
  std::vector<std::string> in_file = dataset_names(model_group);
  std::map<std::string, bool> seen;
  for (const auto& n : in_file)
    if (selected(n)) seen[n] = false;

  CheckpointLoadReport report;
  std::vector<std::pair<std::string, Tensor<T>*>> targets;
  for (auto& [name, p] : model.named_parameters()) targets.emplace_back(name, &p->mutable_value());
  for (auto& [name, b] : model.named_buffers()) targets.emplace_back(name, b);
  std::vector<std::pair<Tensor<T>*, std::string>> to_load;
  for (auto& [name, tensor] : targets) {
    if (!selected(name)) continue;
    auto it = seen.find(name);
    if (it == seen.end()) {
      report.missing.push_back(name);
      continue;
    }
    it->second = true;
    const Shape shape = dataset_shape(model_group, name);
    if (shape != tensor->shape()) {
      report.shape_mismatches.push_back(name + ": file " + shape_str(shape) + " vs model " + shape_str(tensor->shape()));
      continue;
    }
    to_load.emplace_back(tensor, name);
  }
  for (const auto& [name, used] : seen)
    if (!used) report.unexpected.push_back(name);
  // The optimizer's entries, checked against this optimizer before anything is loaded.
  std::vector<std::string> optimizer_keys;
  std::optional<Handle> opt_group;
  if (optimizer && H5Lexists(file, "optimizer", H5P_DEFAULT) > 0) {
    opt_group.emplace(H5Gopen2(file, "optimizer", H5P_DEFAULT), H5Gclose);
    const std::string type = read_string_attr(*opt_group, "type", path);
    if (type != optimizer->type()) {
      report.optimizer_skipped.push_back("the file's optimizer is '" + type + "', not '" + optimizer->type() + "'");
    } else {
      for (const auto& key : dataset_names(*opt_group)) {
        const std::string problem = optimizer->check_state(key, dataset_shape(*opt_group, key));
        if (problem.empty())
          optimizer_keys.push_back(key);
        else
          report.optimizer_skipped.push_back(problem);
      }
    }
  }
  if (strict &&
      (!report.missing.empty() || !report.unexpected.empty() || !report.shape_mismatches.empty() || !report.optimizer_skipped.empty()))
    throw Error("checkpoint " + path + " does not match the model (load with strict = false to skip these):\n" + report.summary());
  // Read (and checksum) everything first, so a corrupt dataset leaves the model untouched.
  std::vector<Tensor<T>> values, optimizer_values;
  for (auto& [tensor, name] : to_load) values.push_back(read_tensor<T>(model_group, name, path));
  for (const auto& key : optimizer_keys) optimizer_values.push_back(read_tensor<T>(*opt_group, key, path));
  for (size_t i = 0; i < to_load.size(); ++i) {
    to_load[i].first->copy_from(values[i]);
    report.loaded.push_back(to_load[i].second);
  }
  if (opt_group && report.optimizer_skipped.empty()) {
    optimizer->set_lr(read_scalar_attr<double>(*opt_group, "lr", H5T_NATIVE_DOUBLE, path));
    optimizer->set_step_count(read_scalar_attr<int64_t>(*opt_group, "step_count", H5T_NATIVE_INT64, path));
  }
  for (size_t i = 0; i < optimizer_keys.size(); ++i) optimizer->load_state(optimizer_keys[i], optimizer_values[i]);
  report.optimizer_loaded = opt_group.has_value() && !optimizer_keys.empty();
  return report;
}

template void save_checkpoint(const std::string&, Module<float>&, Optimizer<float>*, const CheckpointMeta&);
template void save_checkpoint(const std::string&, Module<double>&, Optimizer<double>*, const CheckpointMeta&);
template CheckpointLoadReport load_checkpoint(const std::string&, Module<float>&, Optimizer<float>*, CheckpointMeta*, bool,
                                              const std::vector<std::string>&);
template CheckpointLoadReport load_checkpoint(const std::string&, Module<double>&, Optimizer<double>*, CheckpointMeta*, bool,
                                              const std::vector<std::string>&);

}  // namespace pnp
