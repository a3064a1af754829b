#pragma once
// Internal to lib/io: a file written completely or not at all.
#include <cstddef>
#include <cstdint>
#include <string>

namespace scl::io::detail {

/// Writes `size` bytes to "<path>.tmp.<pid>" in the same directory (created or truncated),
/// closes it (a delayed write error, e.g. on NFS, shows there) and renames it to `path`. On any
/// failure the temporary is removed (unless it was not ours: something that open(2) refused,
/// such as a directory) and nothing changes at `path`.
/// @throws scl::RunError "<path>: cannot write <what>: <step> <file>: <strerror>", e.g.
///   "r.h5: cannot write result: write r.h5.tmp.42: No space left on device".
void write_file_atomically(const std::string& path, const void* data, std::size_t size,
                           const char* what);

/// Reserves `bytes` of disk blocks for the open file `fd` without changing its size (fallocate
/// with FALLOC_FL_KEEP_SIZE), so that writes within them need no new space: libhdf5 1.10 cannot
/// recover from a write failing inside it. Returns 0, or the errno that refused the reservation
/// (ENOSPC, EDQUOT, ...); a file system without fallocate(2) gets none and 0 (best effort).
/// RLIMIT_FSIZE is not checked by a size-keeping reservation: see file_size_limit().
int reserve_space(int fd, std::uint64_t bytes);

/// Frees the reserved blocks beyond the end of `fd` (a truncation to the file's own size does, on
/// ext4, XFS and tmpfs; through a grown size first, for file systems that skip a same-size one).
void release_space(int fd);

/// The soft RLIMIT_FSIZE in bytes, or UINT64_MAX without one.
std::uint64_t file_size_limit();

}  // namespace scl::io::detail
