// Writing a file so that a reader (or a crash) sees either the old file or the whole new one,
// never a part: every file the project writes goes through here (Note [Atomic files] in
// docs/architecture.md).
//   1. the bytes go to a temporary file beside the target, named uniquely per process and call
//      (DIR/.NAME.PID.N.tmp), so concurrent writers never share one and a leftover never looks
//      like a result (checkpoint scans look for step_*.h5);
//   2. commit() flushes it to disk (fsync), renames it over the target and syncs the directory;
//   3. an AtomicFile destroyed without commit() (an exception on the way) removes its temporary.
#pragma once

#include <functional>
#include <string>
#include <string_view>

namespace pnp {

class AtomicFile {
 public:
  explicit AtomicFile(std::string path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  const std::string& path() const { return path_; }
  // Where to write (with any library: an ofstream, HDF5, stb), before commit().
  const std::string& temp_path() const { return temp_; }
  // fsync the temporary, rename it over path(), fsync the directory. Throws naming the file.
  void commit();

 private:
  std::string path_, temp_;
  bool committed_ = false;
};

// The whole of `contents` written to `path` through an AtomicFile.
void write_file_atomic(const std::string& path, std::string_view contents);

namespace detail {
// Tests only: called in commit() after the temporary is on disk and before the rename, so a test
// can end the process there (a crash between write and rename). An empty function removes it.
void set_before_rename_hook(std::function<void(const std::string& temp, const std::string& path)> hook);
}  // namespace detail

}  // namespace pnp
