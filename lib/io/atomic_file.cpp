#include "io/atomic_file.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <system_error>

#include "common/error.hpp"

namespace scl::io::detail {

void write_file_atomically(const std::string& path, const void* data, std::size_t size,
                           const char* what) {
  const std::string tmp = fmt::format("{}.tmp.{}", path, ::getpid());
  const auto fail = [&](const char* step, const std::string& file, int err) {
    throw RunError(fmt::format("{}: cannot write {}: {} {}: {}", path, what, step, file,
                               std::generic_category().message(err)));
  };
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail("create", tmp, errno);  // nothing of ours to remove
  const auto* p = static_cast<const unsigned char*>(data);
  std::size_t left = size;
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;  // ENOSPC, EFBIG (RLIMIT_FSIZE with SIGXFSZ ignored), EIO, EDQUOT
      ::close(fd);
      ::unlink(tmp.c_str());
      fail("write", tmp, err);
    }
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  if (::close(fd) != 0 && errno != EINTR) {
    const int err = errno;
    ::unlink(tmp.c_str());
    fail("close", tmp, err);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    throw RunError(fmt::format("{}: cannot write {}: rename from {}: {}", path, what, tmp,
                               std::generic_category().message(err)));
  }
}

int reserve_space(int fd, std::uint64_t bytes) {
  if (bytes == 0 || ::fallocate(fd, FALLOC_FL_KEEP_SIZE, 0, static_cast<off_t>(bytes)) == 0) return 0;
  return errno == EOPNOTSUPP || errno == ENOSYS ? 0 : errno;
}

void release_space(int fd) {
  struct stat st {};
  if (::fstat(fd, &st) != 0) return;
  (void)!::ftruncate(fd, st.st_size + 1);  // may fail at RLIMIT_FSIZE: the next one still frees
  (void)!::ftruncate(fd, st.st_size);
}

std::uint64_t file_size_limit() {
  rlimit fsize{};
  if (::getrlimit(RLIMIT_FSIZE, &fsize) != 0 || fsize.rlim_cur == RLIM_INFINITY) return UINT64_MAX;
  return static_cast<std::uint64_t>(fsize.rlim_cur);
}

}  // namespace scl::io::detail
