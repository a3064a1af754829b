#pragma once
// Internal to lib/io: RAII ownership of HDF5 identifiers and collection of the HDF5 error stack
// into exception messages. Not part of the public API (includes hdf5.h).
#include <hdf5.h>

#include <map>
#include <mutex>
#include <stdexcept>
#include <string>

namespace scl {
class Sha256;
}

namespace scl::io::detail {

/// An HDF5 failure; what() is "<what we tried>: <HDF5 reason>". Translated to scl::RunError with
/// the file path by the public functions.
class Hdf5Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Owns one HDF5 identifier and closes it with the matching H5Xclose.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);

  Handle() = default;
  Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  ~Handle() { close(); }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle(Handle&& other) noexcept : id_(other.id_), closer_(other.closer_) {
    other.id_ = H5I_INVALID_HID;
  }
  Handle& operator=(Handle&& other) noexcept {
    if (this != &other) {
      close();
      id_ = other.id_;
      closer_ = other.closer_;
      other.id_ = H5I_INVALID_HID;
    }
    return *this;
  }

  hid_t get() const { return id_; }

  /// Closes now; returns the H5Xclose status (0 when nothing was open).
  herr_t close() {
    herr_t status = 0;
    if (id_ >= 0 && closer_ != nullptr) status = closer_(id_);
    id_ = H5I_INVALID_HID;
    return status;
  }

 private:
  hid_t id_{H5I_INVALID_HID};
  Closer closer_{nullptr};
};

/// The current thread's HDF5 error stack as one line (most specific cause last), then cleared.
std::string take_error_stack();

/// Throws Hdf5Error("<what>: <error stack>").
[[noreturn]] void fail(const std::string& what);

/// Wraps a freshly returned identifier; fails with `what` when it is negative.
Handle checked(hid_t id, Handle::Closer closer, const std::string& what);

/// Fails with `what` when an HDF5 call returned a negative status.
inline void check(herr_t status, const std::string& what) {
  if (status < 0) fail(what);
}

/// Serialises lib/io's use of the HDF5 library (the sweep writes from several threads). A
/// thread-safe HDF5 build serialises its API calls anyway, so this costs no throughput; with a
/// build that is not thread-safe (the default of conda and Homebrew) it is what keeps concurrent
/// writes and the process-wide error-printing switch correct. Holders must not call back into
/// lib/io.
std::mutex& library_mutex();

/// Switches HDF5's automatic error printing off for its lifetime (per thread in thread-safe
/// builds) and restores the previous handler afterwards.
class SilenceErrors {
 public:
  SilenceErrors();
  ~SilenceErrors();
  SilenceErrors(const SilenceErrors&) = delete;
  SilenceErrors& operator=(const SilenceErrors&) = delete;

 private:
  H5E_auto2_t old_func_{nullptr};
  void* old_data_{nullptr};
};

/// Adds `v` to `h` as 8 little-endian bytes (the rank and extents of dataset_digest).
void digest_u64(Sha256& h, std::uint64_t v);

/// SHA-256 of one dataset: its rank, its extents (8 bytes each, little-endian) and its raw bytes
/// in memory order (the file's little-endian types on the hosts scl supports).
std::string dataset_digest(const hsize_t* dims, std::size_t rank, const void* data, std::size_t bytes);

/// data_sha256: SHA-256 of "<path> <dataset digest>\n" for every dataset, in path order.
std::string combine_digests(const std::map<std::string, std::string>& digests);

/// Opens a file read-only through lib/io's checked driver (every metadata read bounds-checked
/// against the file's size: a damaged or hostile file is an Hdf5Error, not a crash). Callers hold
/// library_mutex().
Handle open_checked_file(const std::string& path);
/// A scalar string / integer attribute `name` of `obj` (at `where`, for messages).
/// @throws Hdf5Error naming it when missing or of another type or shape.
std::string read_string_attr(hid_t obj, const std::string& where, const char* name);
long long read_integer_attr(hid_t obj, const std::string& where, const char* name);

}  // namespace scl::io::detail
