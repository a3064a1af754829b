#include "io/hdf5_handle.hpp"

#include "common/sha256.hpp"

#include <vector>

namespace scl::io::detail {
namespace {

herr_t collect_entry(unsigned /*n*/, const H5E_error2_t* entry, void* client) {
  auto* out = static_cast<std::vector<std::string>*>(client);
  std::string line = entry->func_name != nullptr ? std::string(entry->func_name) + "(): " : "";
  line += entry->desc != nullptr ? entry->desc : "";
  out->push_back(line);
  return 0;
}

}  // namespace

std::string take_error_stack() {
  // Walking downward lists the API call first and the most specific cause (errno text of a
  // failed open, for instance) last; the two ends carry the useful information.
  std::vector<std::string> entries;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_DOWNWARD, collect_entry, &entries);
  H5Eclear2(H5E_DEFAULT);
  if (entries.empty()) return "unknown HDF5 error";
  if (entries.size() == 1) return entries.front();
  return entries.front() + " <- " + entries.back();
}

void fail(const std::string& what) { throw Hdf5Error(what + ": " + take_error_stack()); }

Handle checked(hid_t id, Handle::Closer closer, const std::string& what) {
  if (id < 0) fail(what);
  return Handle(id, closer);
}

std::mutex& library_mutex() {
  // HDF5's own state is process-wide; so is the lock that guards it.
  static std::mutex mutex;
  return mutex;
}

SilenceErrors::SilenceErrors() {
  H5Eget_auto2(H5E_DEFAULT, &old_func_, &old_data_);
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
}

SilenceErrors::~SilenceErrors() { H5Eset_auto2(H5E_DEFAULT, old_func_, old_data_); }

void digest_u64(Sha256& h, std::uint64_t v) {
  unsigned char le[8];
  for (int i = 0; i < 8; ++i) le[i] = static_cast<unsigned char>(v >> (8 * i));
  h.update(le, 8);
}

std::string dataset_digest(const hsize_t* dims, std::size_t rank, const void* data, std::size_t bytes) {
  Sha256 h;
  digest_u64(h, rank);
  for (std::size_t i = 0; i < rank; ++i) digest_u64(h, dims[i]);
  if (bytes > 0) h.update(data, bytes);
  return h.hex();
}

std::string combine_digests(const std::map<std::string, std::string>& digests) {
  Sha256 h;
  for (const auto& [path, digest] : digests) h.update(path + " " + digest + "\n");
  return h.hex();
}

}  // namespace scl::io::detail
