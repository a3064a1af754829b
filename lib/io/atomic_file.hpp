#pragma once
// Internal to lib/io: a file written completely or not at all.
#include <cstddef>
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

}  // namespace scl::io::detail
