// Atomic file writes; see atomic_file.h.
#include "autograd/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>

#include "autograd/error.h"

namespace pnp {

namespace {

std::atomic<uint64_t> temp_counter{0};

std::mutex& hook_mutex() {
  static std::mutex m;
  return m;
}

std::function<void(const std::string&, const std::string&)>& hook() {
  static std::function<void(const std::string&, const std::string&)> h;
  return h;
}

// fsync of a file or directory by path; false (with errno) when it cannot be opened or synced.
bool fsync_path(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) return false;
  const bool ok = ::fsync(fd) == 0;
  ::close(fd);
  return ok;
}

std::string directory_of(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  return parent.empty() ? std::string(".") : parent.string();
}

}  // namespace

AtomicFile::AtomicFile(std::string path) : path_(std::move(path)) {
  PNP_CHECK(!path_.empty(), "AtomicFile: empty path");
  const std::filesystem::path p(path_);
  std::string name = p.filename().string();  // built by appending: GCC 12 warns falsely on "." + std::string
  name.insert(0, 1, '.');
  name.append(".").append(std::to_string(::getpid())).append(".").append(std::to_string(temp_counter++)).append(".tmp");
  temp_ = (p.parent_path() / name).string();
}

AtomicFile::~AtomicFile() {
  if (!committed_) std::remove(temp_.c_str());
}

void AtomicFile::commit() {
  PNP_CHECK(!committed_, "AtomicFile: ", path_, " was committed already");
  PNP_CHECK(::access(temp_.c_str(), F_OK) == 0, "cannot write ", path_, ": its temporary file ", temp_,
            " was never written (does the folder exist and is it writable?)");
  PNP_CHECK(fsync_path(temp_), "cannot write ", path_, ": fsync of ", temp_, " failed (", std::strerror(errno), ")");
  {
    std::lock_guard<std::mutex> lock(hook_mutex());
    if (hook()) hook()(temp_, path_);
  }
  PNP_CHECK(std::rename(temp_.c_str(), path_.c_str()) == 0, "cannot rename ", temp_, " over ", path_, " (", std::strerror(errno), ")");
  committed_ = true;
  fsync_path(directory_of(path_));  // best effort: some file systems refuse a directory fsync
}

void write_file_atomic(const std::string& path, std::string_view contents) {
  AtomicFile file(path);
  std::FILE* f = std::fopen(file.temp_path().c_str(), "wb");
  PNP_CHECK(f, "cannot write ", path, ": cannot create ", file.temp_path(), " (", std::strerror(errno),
            "; does the folder exist and is it writable?)");
  const bool written = std::fwrite(contents.data(), 1, contents.size(), f) == contents.size();
  const bool closed = std::fclose(f) == 0;
  PNP_CHECK(written && closed, "cannot write ", path, ": writing ", file.temp_path(), " failed (disk full?)");
  file.commit();
}

namespace detail {
void set_before_rename_hook(std::function<void(const std::string&, const std::string&)> h) {
  std::lock_guard<std::mutex> lock(hook_mutex());
  hook() = std::move(h);
}
}  // namespace detail

}  // namespace pnp
