// The atomic file writer: the target holds the old or the whole new contents, never a part; a
// crash between the write and the rename leaves the old file; an abandoned write leaves nothing.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "autograd/atomic_file.h"
#include "autograd/error.h"

using namespace pnp;
namespace fs = std::filesystem;

namespace {

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("pnp_atomic_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string read(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

int entries(const fs::path& dir) {
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++n;
  return n;
}

}  // namespace

TEST(AtomicFile, WritesAndReplacesLeavingNothingElse) {
  const fs::path dir = temp_dir("write");
  const std::string path = (dir / "a.json").string();
  write_file_atomic(path, "first");
  EXPECT_EQ(read(path), "first");
  write_file_atomic(path, "second, longer");
  EXPECT_EQ(read(path), "second, longer");
  EXPECT_EQ(entries(dir), 1);  // no temporary left beside it
  // Two writers of one path never share a temporary, and it is hidden with a .tmp extension.
  AtomicFile a(path), b(path);
  EXPECT_NE(a.temp_path(), b.temp_path());
  EXPECT_EQ(fs::path(a.temp_path()).parent_path(), dir);
  EXPECT_EQ(fs::path(a.temp_path()).filename().string()[0], '.');
  EXPECT_EQ(fs::path(a.temp_path()).extension(), ".tmp");
  fs::remove_all(dir);
}

TEST(AtomicFile, AnAbandonedWriteRemovesItsTemporary) {
  const fs::path dir = temp_dir("abandon");
  const std::string path = (dir / "b.txt").string();
  write_file_atomic(path, "old");
  {
    AtomicFile f(path);
    std::ofstream(f.temp_path()) << "half of the new";
    // no commit(): an exception on the way, say
  }
  EXPECT_EQ(read(path), "old");
  EXPECT_EQ(entries(dir), 1);
  fs::remove_all(dir);
}

TEST(AtomicFile, ACrashBetweenWriteAndRenameLeavesTheOldFile) {
  const fs::path dir = temp_dir("crash");
  const std::string path = (dir / "c.txt").string();
  write_file_atomic(path, "old contents");
  // The child process writes the new contents, reaches the rename, and dies there.
  EXPECT_EXIT(
      {
        detail::set_before_rename_hook([](const std::string&, const std::string&) { std::_Exit(7); });
        write_file_atomic(path, "new contents that never land");
      },
      ::testing::ExitedWithCode(7), "");
  EXPECT_EQ(read(path), "old contents");
  // The dead process's temporary stays (nobody could remove it), hidden beside the file.
  int temporaries = 0;
  for (const auto& e : fs::directory_iterator(dir)) temporaries += e.path().extension() == ".tmp";
  EXPECT_EQ(temporaries, 1);
  fs::remove_all(dir);
}

TEST(AtomicFile, ErrorsNameTheFile) {
  try {
    write_file_atomic("/nonexistent_dir_pnp/x.json", "x");
    FAIL() << "wrote into a folder that does not exist";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent_dir_pnp/x.json"), std::string::npos) << e.what();
  }
  AtomicFile never_written("/tmp/pnp_atomic_never_written.txt");
  EXPECT_THROW(never_written.commit(), Error);
}
