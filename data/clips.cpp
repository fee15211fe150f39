// Clips, augmentation, the frame loader and its HDF5 cache; see clips.h.
#include "data/clips.h"

#include <hdf5.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "autograd/atomic_file.h"
#include "autograd/error.h"
#include "autograd/progress.h"

namespace pnp {

namespace {

const double kPi = 3.14159265358979323846;

uint64_t mix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// RAII for HDF5 ids (Debian's libhdf5 is built thread-safe, so the worker thread may read).
struct H5 {
  hid_t id;
  herr_t (*close)(hid_t);
  H5(hid_t h, herr_t (*c)(hid_t)) : id(h), close(c) {}
  ~H5() {
    if (id >= 0) close(id);
  }
  H5(const H5&) = delete;
  H5& operator=(const H5&) = delete;
  operator hid_t() const { return id; }
};

std::string frame_key(const std::string& scene, int32_t frame) { return "/" + scene + "/" + std::to_string(frame); }

// HDF5 prints its error stack by default, per thread; our messages say what went wrong instead.
void quiet_hdf5() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

void write_string_attribute(hid_t obj, const char* name, const std::string& value) {
  H5 type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type, value.size() + 1);
  H5 space(H5Screate(H5S_SCALAR), H5Sclose);
  H5 attr(H5Acreate2(obj, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  H5Awrite(attr, type, value.c_str());
}

std::string read_string_attribute(hid_t obj, const char* name) {
  if (H5Aexists(obj, name) <= 0) return "";
  H5 attr(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  H5 type(H5Aget_type(attr), H5Tclose);
  std::string value(H5Tget_size(type), '\0');
  H5 mem(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(mem, value.size());
  if (H5Aread(attr, mem, value.data()) < 0) return "";
  value.resize(std::strlen(value.c_str()));
  return value;
}

}  // namespace

Augmentation Augmentation::sample(Rng& rng, const AugmentConfig& c) {
  Augmentation a;
  if (!c.enabled) return a;
  a.scale = rng.uniform(c.scale[0], c.scale[1]);
  a.rotation = rng.uniform(-c.rotate_deg, c.rotate_deg) * kPi / 180;
  a.tx = rng.uniform(-c.translate_xy_m, c.translate_xy_m);
  a.ty = rng.uniform(-c.translate_xy_m, c.translate_xy_m);
  a.tz = rng.uniform(-c.translate_z_m, c.translate_z_m);
  a.flip = c.flip && rng.uniform() < 0.5;
  return a;
}

void Augmentation::apply_points(Tensor<float>& points) const {
  if (is_identity()) return;
  const int64_t n = points.size(0), stride = points.size(1);
  float* p = points.data();
  const double c = std::cos(rotation) * scale, s = std::sin(rotation) * scale, f = flip ? -1 : 1;
  for (int64_t i = 0; i < n; ++i) {
    const double x = p[i * stride], y = f * p[i * stride + 1], z = p[i * stride + 2];
    p[i * stride] = float(c * x - s * y + tx);
    p[i * stride + 1] = float(s * x + c * y + ty);
    p[i * stride + 2] = float(scale * z + tz);
  }
}

void Augmentation::apply_box(BoxLabel& b) const {
  if (is_identity()) return;
  const double c = std::cos(rotation), s = std::sin(rotation), f = flip ? -1 : 1;
  const double x = b.x, y = f * b.y;
  b.x = scale * (c * x - s * y) + tx;
  b.y = scale * (s * x + c * y) + ty;
  b.z = scale * b.z + tz;
  b.width *= scale;
  b.length *= scale;
  b.height *= scale;
  b.yaw = std::remainder(f * b.yaw + rotation, 2 * kPi);
  const double vx = b.vx, vy = f * b.vy;
  b.vx = scale * (c * vx - s * vy);
  b.vy = scale * (s * vx + c * vy);
  for (auto& p : b.future) {
    const double px = p[0], py = f * p[1];
    p = {scale * (c * px - s * py) + tx, scale * (s * px + c * py) + ty};
  }
}

RigidTransform Augmentation::conjugate(const RigidTransform& m) const {
  // A(p) = s R F p + t and A^-1(q) = (R F)^-1 (q - t) / s, so A M A^-1 (q) = Q (q - t) + s R F m_t + t
  // with Q = (R F) M_R (R F)^-1: a rotation (F is its own inverse), the scale cancels.
  const double c = std::cos(rotation), s = std::sin(rotation);
  Eigen::Matrix3d rf;
  rf << c, -s, 0, s, c, 0, 0, 0, 1;
  if (flip) rf.col(1) = -rf.col(1);
  const Eigen::Vector3d t(tx, ty, tz);
  RigidTransform out;
  out.rotation = rf * m.rotation * rf.transpose();
  out.translation = -out.rotation * t + scale * (rf * m.translation) + t;
  return out;
}

DatasetIndex::DatasetIndex(const NuScenes& ns, const std::vector<Row>& scene_rows, const FrameConfig& config) {
  for (Row r : scene_rows) scenes.push_back(scene_frames(ns, r, config));
}

int64_t DatasetIndex::frame_count() const {
  int64_t n = 0;
  for (const SceneFrames& s : scenes) n += int64_t(s.frames.size());
  return n;
}

ClipSampler::ClipSampler(const DatasetIndex& index, int32_t length, uint64_t seed, const AugmentConfig& augment)
    : length_(length), seed_(seed), augment_(augment) {
  PNP_CHECK(length >= 1, "ClipSampler: clip length must be >= 1, got ", length);
  for (int32_t s = 0; s < int32_t(index.scenes.size()); ++s)
    for (int32_t f = 0; f + length <= int32_t(index.scenes[size_t(s)].frames.size()); ++f) starts_.emplace_back(s, f);
  PNP_CHECK(!starts_.empty(), "ClipSampler: no scene has ", length, " frames (clip length too long for the split?)");
}

ClipSpec ClipSampler::spec(int64_t clip_index) const {
  Rng rng(mix(seed_ ^ mix(uint64_t(clip_index))));
  const auto& [scene, start] = starts_[size_t(rng.randint(0, int64_t(starts_.size())))];
  return {scene, start, length_, Augmentation::sample(rng, augment_)};
}

std::vector<ClipSpec> sequential_clips(const DatasetIndex& index) {
  std::vector<ClipSpec> out;
  for (int32_t s = 0; s < int32_t(index.scenes.size()); ++s)
    if (!index.scenes[size_t(s)].frames.empty()) out.push_back({s, 0, int32_t(index.scenes[size_t(s)].frames.size()), {}});
  return out;
}

// Read side of the frame cache.
class FrameCache {
 public:
  FrameCache(const std::string& path, const SweepConfig& sweeps) : path_(path), file_(-1, H5Fclose) {
    quiet_hdf5();
    PNP_CHECK(std::filesystem::exists(path), "frame cache not found: ", path,
              " (build it with pnp_data prepare, or set cache_path to \"\")");
    file_.id = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    PNP_CHECK(file_.id >= 0, "cannot open the frame cache ", path, " as HDF5 (rebuild it with pnp_data prepare)");
    int stored[1] = {0};
    double stored_distance[1] = {0};
    PNP_CHECK(read_int_attribute(file_, "sweeps", stored) && read_double_attribute(file_, "min_distance_m", stored_distance),
              "frame cache ", path, " has no sweeps/min_distance_m attributes (rebuild it with pnp_data prepare)");
    PNP_CHECK(stored[0] == sweeps.sweeps && stored_distance[0] == sweeps.min_distance_m, "frame cache ", path,
              " was built with sweeps = ", stored[0], ", min_distance_m = ", stored_distance[0], " but the loader wants ", sweeps.sweeps,
              ", ", sweeps.min_distance_m, ": rebuild it with pnp_data prepare");
  }

  // Reads one frame; `sample_data` is the frame's own sweep token, checked against the cache's.
  void read(const std::string& scene, int32_t frame, const std::string& sample_data, Tensor<float>& points, IndexTensor& sweep) const {
    quiet_hdf5();
    const std::string key = frame_key(scene, frame);
    PNP_CHECK(H5Lexists(file_, ("/" + scene).c_str(), H5P_DEFAULT) > 0 && H5Lexists(file_, key.c_str(), H5P_DEFAULT) > 0, "frame cache ",
              path_, " has no frame ", key, " (built for another split? rebuild with pnp_data prepare)");
    H5 group(H5Gopen2(file_, key.c_str(), H5P_DEFAULT), H5Gclose);
    PNP_CHECK(read_string_attribute(group, "sample_data") == sample_data, "frame cache ", path_, ": frame ", key,
              " was built from another dataset (its sample_data token differs): rebuild it with pnp_data prepare");
    H5 pts(H5Dopen2(group, "points", H5P_DEFAULT), H5Dclose);
    H5 sw(H5Dopen2(group, "sweep", H5P_DEFAULT), H5Dclose);
    PNP_CHECK(pts.id >= 0 && sw.id >= 0, "frame cache ", path_, ": frame ", key, " is incomplete (rebuild with pnp_data prepare)");
    H5 space(H5Dget_space(pts), H5Sclose);
    hsize_t dims[2] = {0, 0};
    PNP_CHECK(H5Sget_simple_extent_ndims(space) == 2 && H5Sget_simple_extent_dims(space, dims, nullptr) == 2 && dims[1] == 3,
              "frame cache ", path_, ": ", key, "/points is not [N, 3]");
    const int64_t n = int64_t(dims[0]);
    points = Tensor<float>::empty({n, 3});
    std::vector<uint8_t> sweep_bytes(static_cast<size_t>(n));
    PNP_CHECK(n == 0 || (H5Dread(pts, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, points.data()) >= 0 &&
                         H5Dread(sw, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, sweep_bytes.data()) >= 0),
              "frame cache ", path_, ": reading ", key, " failed (corrupt file? rebuild with pnp_data prepare)");
    sweep = IndexTensor::empty({n});
    for (int64_t i = 0; i < n; ++i) sweep.data()[i] = sweep_bytes[size_t(i)];
  }

 private:
  static bool read_int_attribute(hid_t file, const char* name, int* out) {
    if (H5Aexists(file, name) <= 0) return false;
    H5 a(H5Aopen(file, name, H5P_DEFAULT), H5Aclose);
    return H5Aread(a, H5T_NATIVE_INT, out) >= 0;
  }
  static bool read_double_attribute(hid_t file, const char* name, double* out) {
    if (H5Aexists(file, name) <= 0) return false;
    H5 a(H5Aopen(file, name, H5P_DEFAULT), H5Aclose);
    return H5Aread(a, H5T_NATIVE_DOUBLE, out) >= 0;
  }
  std::string path_;
  H5 file_;
};

FrameLoader::FrameLoader(const NuScenes& ns, const DatasetIndex& index, const LoaderConfig& config)
    : ns_(ns), index_(index), config_(config) {
  config_.voxels.validate();
  PNP_CHECK(config_.voxels.sweeps == config_.sweeps.sweeps, "LoaderConfig: voxels.sweeps (", config_.voxels.sweeps,
            ") must equal sweeps.sweeps (", config_.sweeps.sweeps, ")");
  if (!config_.cache_path.empty()) cache_ = std::make_unique<FrameCache>(config_.cache_path, config_.sweeps);
}

FrameLoader::~FrameLoader() = default;

void FrameLoader::points(int32_t scene, int32_t frame, Tensor<float>& points, IndexTensor& sweep) const {
  const SceneFrames& s = index_.scenes[size_t(scene)];
  if (cache_) {
    cache_->read(s.name, frame, ns_.token("sample_data", s.frames[size_t(frame)].sample_data), points, sweep);
    return;
  }
  SweepCloud cloud = aggregate_sweeps(ns_, s.sweeps, s.frames[size_t(frame)].sweep, config_.sweeps);
  const int64_t n = cloud.points.size(0);
  points = Tensor<float>::empty({n, 3});
  for (int64_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) points.data()[i * 3 + c] = cloud.points.data()[i * 5 + c];
  sweep = std::move(cloud.sweep);
}

ClipFrame FrameLoader::load(int32_t scene, int32_t frame, const Augmentation& augmentation) const {
  const SceneFrames& s = index_.scenes[size_t(scene)];
  PNP_CHECK(frame >= 0 && frame < int32_t(s.frames.size()), "FrameLoader: frame ", frame, " outside scene '", s.name, "' (",
            s.frames.size(), " frames)");
  ClipFrame out;
  out.scene = scene;
  out.frame_index = frame;
  out.frame = s.frames[size_t(frame)];
  out.ego_to_global = ego_to_global(ns_, out.frame.sample_data);
  Tensor<float> pts;
  IndexTensor sweep;
  points(scene, frame, pts, sweep);
  augmentation.apply_points(pts);
  out.points = pts.size(0);
  out.voxels = voxelize(pts, sweep, config_.voxels);
  out.labels = frame_labels(ns_, out.frame, config_.labels);
  for (BoxLabel& b : out.labels) {
    augmentation.apply_box(b);
    b.in_range = b.x >= config_.labels.x_min && b.x < config_.labels.x_max && b.y >= config_.labels.y_min && b.y < config_.labels.y_max;
  }
  if (frame > 0) out.dt_s = 1e-6 * double(out.frame.timestamp - s.frames[size_t(frame - 1)].timestamp);
  set_ego_motion(s, out, augmentation);
  return out;
}

void FrameLoader::set_ego_motion(const SceneFrames& s, ClipFrame& out, const Augmentation& augmentation) const {
  const int32_t k = out.frame.sweep, n = int32_t(s.sweeps.size());
  const int32_t other = k > 0 ? k - 1 : k + 1;  // the sweep before (after, at the chain's start)
  if (other >= n) return;                       // a chain of one sweep: no motion known
  const NuScenesTables& t = ns_.tables();
  const double dt =
      1e-6 * double(t.sample_data[size_t(s.sweeps[size_t(k)])].timestamp - t.sample_data[size_t(s.sweeps[size_t(other)])].timestamp);
  if (dt == 0) return;
  const RigidTransform other_pose = ego_to_global(ns_, s.sweeps[size_t(other)]);
  const Eigen::Vector3d v = out.ego_to_global.rotation.transpose() * (out.ego_to_global.translation - other_pose.translation) / dt;
  const double yaw_rate = std::remainder(out.ego_to_global.yaw() - other_pose.yaw(), 2 * kPi) / dt;
  // In augmented axes: the linear part s R F of the augmentation; a flip reverses the turning.
  const double c = std::cos(augmentation.rotation), sn = std::sin(augmentation.rotation), f = augmentation.flip ? -1 : 1;
  out.ego_vx = augmentation.scale * (c * v.x() - sn * f * v.y());
  out.ego_vy = augmentation.scale * (sn * v.x() + c * f * v.y());
  out.ego_yaw_rate = f * yaw_rate;
}

RigidTransform Clip::transform(int32_t from, int32_t to) const {
  PNP_CHECK(from >= 0 && to >= 0 && from < int32_t(frames.size()) && to < int32_t(frames.size()), "Clip::transform: frames ", from, " -> ",
            to, " outside a clip of ", frames.size());
  const RigidTransform ego = frames[size_t(to)].ego_to_global.inverse() * frames[size_t(from)].ego_to_global;
  return spec.augmentation.conjugate(ego);
}

BoxLabel transform_box(const BoxLabel& box, const RigidTransform& m) {
  BoxLabel b = box;
  const Eigen::Vector3d c = m.apply(Eigen::Vector3d(box.x, box.y, box.z));
  b.x = c.x(), b.y = c.y(), b.z = c.z();
  b.yaw = std::remainder(box.yaw + m.yaw(), 2 * kPi);
  const Eigen::Vector3d v = m.rotation * Eigen::Vector3d(box.vx, box.vy, 0);
  b.vx = v.x(), b.vy = v.y();
  for (auto& p : b.future) {
    const Eigen::Vector3d q = m.apply(Eigen::Vector3d(p[0], p[1], c.z()));
    p = {q.x(), q.y()};
  }
  return b;
}

Clip FrameLoader::load(const ClipSpec& spec) const {
  Clip clip;
  clip.spec = spec;
  for (int32_t k = 0; k < spec.length; ++k) clip.frames.push_back(load(spec.scene, spec.start + k, spec.augmentation));
  return clip;
}

void write_frame_cache(const NuScenes& ns, const DatasetIndex& index, const SweepConfig& sweeps, const std::string& path, bool quiet) {
  PNP_CHECK(sweeps.sweeps >= 1 && sweeps.sweeps <= 256, "pnp_data prepare: the cache stores sweep indices as uint8; sweeps must be 1..256");
  quiet_hdf5();
  AtomicFile atomic(path);
  const std::string& tmp = atomic.temp_path();
  H5 file(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
  PNP_CHECK(file.id >= 0, "pnp_data prepare: cannot create ", path, " (its temporary ", tmp,
            ": does the folder exist and is it writable?)");
  {
    H5 scalar(H5Screate(H5S_SCALAR), H5Sclose);
    H5 a(H5Acreate2(file, "sweeps", H5T_NATIVE_INT, scalar, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    const int v = sweeps.sweeps;
    H5Awrite(a, H5T_NATIVE_INT, &v);
    H5 b(H5Acreate2(file, "min_distance_m", H5T_NATIVE_DOUBLE, scalar, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    H5Awrite(b, H5T_NATIVE_DOUBLE, &sweeps.min_distance_m);
  }
  ProgressBar progress("prepare", index.frame_count(), "frames", quiet);
  for (const SceneFrames& s : index.scenes) {
    H5 scene_group(H5Gcreate2(file, ("/" + s.name).c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    PNP_CHECK(scene_group.id >= 0, "pnp_data prepare: cannot create group ", s.name, " in ", path);
    for (int32_t f = 0; f < int32_t(s.frames.size()); ++f) {
      const SweepCloud cloud = aggregate_sweeps(ns, s.sweeps, s.frames[size_t(f)].sweep, sweeps);
      const hsize_t n = hsize_t(cloud.points.size(0));
      std::vector<float> pts(n * 3);
      std::vector<uint8_t> sw(n);
      for (hsize_t i = 0; i < n; ++i) {
        for (int c = 0; c < 3; ++c) pts[i * 3 + hsize_t(c)] = cloud.points.data()[i * 5 + hsize_t(c)];
        sw[i] = uint8_t(cloud.sweep.data()[i]);
      }
      H5 group(H5Gcreate2(file, frame_key(s.name, f).c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
      write_string_attribute(group, "sample_data", ns.token("sample_data", s.frames[size_t(f)].sample_data));
      const hsize_t dims[2] = {n, 3};
      H5 space(H5Screate_simple(2, dims, nullptr), H5Sclose), space1(H5Screate_simple(1, dims, nullptr), H5Sclose);
      H5 d(H5Dcreate2(group, "points", H5T_NATIVE_FLOAT, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
      H5 e(H5Dcreate2(group, "sweep", H5T_NATIVE_UINT8, space1, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
      PNP_CHECK(d.id >= 0 && e.id >= 0 &&
                    (n == 0 || (H5Dwrite(d, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, pts.data()) >= 0 &&
                                H5Dwrite(e, H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, sw.data()) >= 0)),
                "pnp_data prepare: writing ", frame_key(s.name, f), " to ", path, " failed (disk full?)");
      progress.tick();
    }
  }
  PNP_CHECK(H5Fflush(file, H5F_SCOPE_GLOBAL) >= 0, "pnp_data prepare: flushing ", path, " failed");
  const hid_t id = file.id;
  file.id = -1;
  PNP_CHECK(H5Fclose(id) >= 0, "pnp_data prepare: closing ", path, " failed (disk full?)");
  atomic.commit();
}

BackgroundLoader::BackgroundLoader(const FrameLoader& loader, std::function<ClipSpec(int64_t)> specs, int64_t count, int depth)
    : loader_(loader), specs_(std::move(specs)), count_(count), depth_(std::max(1, depth)) {
  worker_ = std::thread([this] { run(); });
}

BackgroundLoader::~BackgroundLoader() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  changed_.notify_all();
  worker_.join();
}

void BackgroundLoader::run() {
  for (;;) {
    int64_t i = 0;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait(lock, [&] { return stop_ || int(ready_.size()) < depth_; });
      if (stop_ || produced_ >= count_) return;
      i = produced_;
    }
    try {
      Clip clip = loader_.load(specs_(i));
      std::lock_guard<std::mutex> lock(mutex_);
      ready_.push_back(std::move(clip));
      ++produced_;
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex_);
      error_ = std::current_exception();
      produced_ = count_;
    }
    changed_.notify_all();
  }
}

std::optional<Clip> BackgroundLoader::next() {
  const auto t0 = std::chrono::steady_clock::now();
  std::unique_lock<std::mutex> lock(mutex_);
  changed_.wait(lock, [&] { return !ready_.empty() || error_ || consumed_ >= count_; });
  wait_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!ready_.empty()) {
    Clip clip = std::move(ready_.front());
    ready_.pop_front();
    ++consumed_;
    lock.unlock();
    changed_.notify_all();
    return clip;
  }
  if (error_) std::rethrow_exception(error_);
  return std::nullopt;
}

}  // namespace pnp
