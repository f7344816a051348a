// The one crash-safe write (atomic_file.hpp).
#include "checkpoint/atomic_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include "checkpoint/errors.hpp"

namespace dragsim {
namespace fs = std::filesystem;

namespace {

[[noreturn]] void fail(const std::string& what, const std::string& path, int err) {
  throw RunFailure(what + " " + path + ": " + std::strerror(err));
}

// An open descriptor that closes itself on the way out of an error.
struct Fd {
  int fd = -1;
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
};

// fsync a descriptor and close it, checking both: NFS reports deferred write errors at the
// close of the descriptor that wrote.
void sync_and_close(Fd& f, const std::string& tmp) {
  if (::fsync(f.fd) != 0) fail("cannot fsync", tmp, errno);
  const int fd = f.fd;
  f.fd = -1;
  if (::close(fd) != 0) fail("cannot close", tmp, errno);
}

// Rename the synced file over `path` and make the rename durable by syncing the folder.
void commit(const std::string& tmp, const fs::path& path) {
  if (::rename(tmp.c_str(), path.c_str()) != 0) fail("cannot rename " + tmp + " to", path.string(), errno);
  const fs::path parent = path.has_parent_path() ? path.parent_path() : fs::path(".");
  Fd d;
  d.fd = ::open(parent.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (d.fd < 0 || ::fsync(d.fd) != 0) fail("cannot fsync the folder of", path.string(), errno);
}

}  // namespace

void write_file_atomically(const fs::path& path, const std::function<void(const std::string&)>& fill) {
  const std::string tmp = path.string() + ".tmp";
  try {
    fill(tmp);  // the filler closed its own descriptor, checked (an ofstream's close, H5Fclose)
    {
      Fd f;
      f.fd = ::open(tmp.c_str(), O_WRONLY | O_CLOEXEC);
      if (f.fd < 0) fail("cannot reopen", tmp, errno);
      sync_and_close(f, tmp);
    }
    commit(tmp, path);
  } catch (...) {
    ::unlink(tmp.c_str());  // no partial file survives a failure
    throw;
  }
}

void write_file_atomically(const fs::path& path, const void* data, std::size_t bytes) {
  const std::string tmp = path.string() + ".tmp";
  try {
    Fd f;
    f.fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (f.fd < 0) fail("cannot create", tmp, errno);
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t done = 0; done < bytes;) {
      const ssize_t n = ::write(f.fd, p + done, bytes - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) fail("cannot write", path.string(), n < 0 ? errno : EIO);  // ENOSPC, EFBIG, EIO, ...
      done += static_cast<std::size_t>(n);
    }
    sync_and_close(f, tmp);  // on the descriptor that wrote
    commit(tmp, path);
  } catch (...) {
    ::unlink(tmp.c_str());  // no partial file survives a failure
    throw;
  }
}

void write_file_atomically(const fs::path& path, const std::string& text) {
  write_file_atomically(path, text.data(), text.size());
}

}  // namespace dragsim
