#include "io/run_pack.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <climits>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <system_error>

#include "common/error.hpp"
#include "common/sha256.hpp"
#include "io/atomic_file.hpp"
#include "io/hdf5_handle.hpp"

namespace scl::io {

namespace {

using detail::check;
using detail::checked;
using detail::Handle;
using detail::Hdf5Error;

constexpr int kPackFormat = 1;
constexpr int kDeflateLevel = 6;
/// The index columns, in file order.
constexpr const char* kU64Columns[] = {"seed", "offset", "size", "image_size"};
constexpr std::size_t kShaLength = 64;
/// Bytes of `images` read at a time by verify().
constexpr std::uint64_t kReadBlock = std::uint64_t{8} << 20;

std::string error_text(int err) { return std::generic_category().message(err); }

std::string sha_of(const unsigned char* data, std::size_t size) {
  Sha256 h;
  h.update(data, size);
  return h.hex();
}

// ---------------------------------------------------------------------------------------------
// Reading (callers hold the library mutex).

std::vector<std::uint64_t> read_u64_column(hid_t file, const char* name, hsize_t rows, const std::string& where) {
  const std::string what = fmt::format("{}: dataset '{}'", where, name);
  Handle set = checked(H5Dopen2(file, name, H5P_DEFAULT), H5Dclose, what);
  Handle space = checked(H5Dget_space(set.get()), H5Sclose, what);
  Handle type = checked(H5Dget_type(set.get()), H5Tclose, what);
  hsize_t dims[1] = {0};
  if (H5Sget_simple_extent_ndims(space.get()) != 1 || H5Sget_simple_extent_dims(space.get(), dims, nullptr) != 1 ||
      dims[0] != rows || H5Tget_class(type.get()) != H5T_INTEGER)
    throw Hdf5Error(fmt::format("{}: expected {} unsigned integers", what, rows));
  std::vector<std::uint64_t> v(static_cast<std::size_t>(rows));
  if (rows > 0) check(H5Dread(set.get(), H5T_NATIVE_UINT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), what);
  return v;
}

std::vector<std::string> read_sha_column(hid_t file, hsize_t rows, const std::string& where) {
  const std::string what = where + ": dataset 'sha256'";
  Handle set = checked(H5Dopen2(file, "sha256", H5P_DEFAULT), H5Dclose, what);
  Handle space = checked(H5Dget_space(set.get()), H5Sclose, what);
  Handle type = checked(H5Dget_type(set.get()), H5Tclose, what);
  hsize_t dims[1] = {0};
  if (H5Sget_simple_extent_ndims(space.get()) != 1 || H5Sget_simple_extent_dims(space.get(), dims, nullptr) != 1 ||
      dims[0] != rows || H5Tget_class(type.get()) != H5T_STRING || H5Tis_variable_str(type.get()) != 0 ||
      H5Tget_size(type.get()) != kShaLength)
    throw Hdf5Error(fmt::format("{}: expected {} strings of {} characters", what, rows, kShaLength));
  std::vector<char> buffer(static_cast<std::size_t>(rows) * kShaLength);
  Handle mem = checked(H5Tcopy(H5T_C_S1), H5Tclose, what);
  check(H5Tset_size(mem.get(), kShaLength), what);
  check(H5Tset_strpad(mem.get(), H5T_STR_NULLPAD), what);
  if (rows > 0) check(H5Dread(set.get(), mem.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()), what);
  std::vector<std::string> out;
  out.reserve(static_cast<std::size_t>(rows));
  for (hsize_t i = 0; i < rows; ++i) out.emplace_back(buffer.data() + i * kShaLength, kShaLength);
  return out;
}

/// Reads bytes [offset, offset + size) of `images` into `out`.
void read_images(hid_t file, std::uint64_t offset, std::uint64_t size, unsigned char* out, const std::string& where) {
  if (size == 0) return;
  const std::string what = where + ": read 'images'";
  Handle set = checked(H5Dopen2(file, "images", H5P_DEFAULT), H5Dclose, what);
  Handle space = checked(H5Dget_space(set.get()), H5Sclose, what);
  const hsize_t start[1] = {offset}, count[1] = {size};
  check(H5Sselect_hyperslab(space.get(), H5S_SELECT_SET, start, nullptr, count, nullptr), what);
  Handle mem = checked(H5Screate_simple(1, count, nullptr), H5Sclose, what);
  check(H5Dread(set.get(), H5T_NATIVE_UCHAR, mem.get(), space.get(), H5P_DEFAULT, out), what);
}

std::uint64_t images_length(hid_t file, const std::string& where) {
  const std::string what = where + ": dataset 'images'";
  Handle set = checked(H5Dopen2(file, "images", H5P_DEFAULT), H5Dclose, what);
  Handle space = checked(H5Dget_space(set.get()), H5Sclose, what);
  Handle type = checked(H5Dget_type(set.get()), H5Tclose, what);
  hsize_t dims[1] = {0};
  if (H5Sget_simple_extent_ndims(space.get()) != 1 || H5Sget_simple_extent_dims(space.get(), dims, nullptr) != 1 ||
      H5Tget_class(type.get()) != H5T_INTEGER || H5Tget_size(type.get()) != 1)
    throw Hdf5Error(what + ": expected a 1-D byte dataset");
  return dims[0];
}

// ---------------------------------------------------------------------------------------------
// Writing (callers hold the library mutex).

void write_string_attr(hid_t obj, const char* name, const std::string& value) {
  const std::string what = fmt::format("/: write attribute '{}'", name);
  Handle type = checked(H5Tcopy(H5T_C_S1), H5Tclose, what);
  check(H5Tset_size(type.get(), std::max<std::size_t>(1, value.size())), what);
  check(H5Tset_strpad(type.get(), H5T_STR_NULLPAD), what);
  Handle space = checked(H5Screate(H5S_SCALAR), H5Sclose, what);
  Handle attr = checked(H5Acreate2(obj, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose, what);
  std::string padded = value;
  padded.resize(std::max<std::size_t>(1, value.size()), '\0');
  check(H5Awrite(attr.get(), type.get(), padded.data()), what);
}

void write_int_attr(hid_t obj, const char* name, long long value) {
  const std::string what = fmt::format("/: write attribute '{}'", name);
  Handle space = checked(H5Screate(H5S_SCALAR), H5Sclose, what);
  Handle attr = checked(H5Acreate2(obj, name, H5T_STD_I64LE, space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose, what);
  const std::int64_t v = value;
  check(H5Awrite(attr.get(), H5T_NATIVE_INT64, &v), what);
}

Handle create_dataset(hid_t file, const char* name, hid_t type, hsize_t rows) {
  const std::string what = fmt::format("create dataset '{}'", name);
  const hsize_t dims[1] = {rows};
  Handle space = checked(H5Screate_simple(1, dims, nullptr), H5Sclose, what);
  Handle dcpl = checked(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, what);
  check(H5Pset_layout(dcpl.get(), H5D_CONTIGUOUS), what);
  check(H5Pset_obj_track_times(dcpl.get(), false), what);
  return checked(H5Dcreate2(file, name, type, space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT), H5Dclose, what);
}

}  // namespace

PackedRun pack_image(std::uint64_t seed, const std::vector<unsigned char>& image) {
  PackedRun run;
  run.seed = seed;
  run.image_size = image.size();
  uLongf bound = compressBound(static_cast<uLong>(image.size()));
  run.stored.resize(bound);
  const int rc = compress2(run.stored.data(), &bound, image.data(), static_cast<uLong>(image.size()), kDeflateLevel);
  if (rc != Z_OK) throw RunError(fmt::format("seed {}: cannot compress the result file for the pack: zlib error {}", seed, rc));
  run.stored.resize(bound);
  run.stored.shrink_to_fit();
  run.sha256 = sha_of(run.stored.data(), run.stored.size());
  return run;
}

PackedRun pack_file(std::uint64_t seed, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw RunError(path + ": cannot read the result file for the pack");
  std::vector<unsigned char> image((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw RunError(path + ": cannot read the result file for the pack");
  return pack_image(seed, image);
}

void write_result_image(const std::string& path, const std::vector<unsigned char>& image) {
  detail::write_file_atomically(path, image.data(), image.size(), "result");
}

bool is_pack(const std::string& path) {
  try {
    const std::lock_guard<std::mutex> lock(detail::library_mutex());
    const detail::SilenceErrors silence;
    if (H5Fis_hdf5(path.c_str()) <= 0) return false;
    Handle file = detail::open_checked_file(path);
    Handle root = checked(H5Gopen2(file.get(), "/", H5P_DEFAULT), H5Gclose, "open root group");
    return H5Aexists(root.get(), "scl_pack") > 0;
  } catch (const std::exception&) {
    return false;
  }
}

RunPack::RunPack(std::string path) : path_(std::move(path)) {
  try {
    const std::lock_guard<std::mutex> lock(detail::library_mutex());
    const detail::SilenceErrors silence;
    Handle file = detail::open_checked_file(path_);
    Handle root = checked(H5Gopen2(file.get(), "/", H5P_DEFAULT), H5Gclose, "open root group");
    const long long format = detail::read_integer_attr(root.get(), "/", "scl_pack");
    if (format != kPackFormat)
      throw Hdf5Error(fmt::format("/: scl_pack is {}, this scl reads format {}", format, kPackFormat));
    config_name_ = detail::read_string_attr(root.get(), "/", "config_name");
    const std::string compression = detail::read_string_attr(root.get(), "/", "compression");
    if (compression != "zlib") throw Hdf5Error("/: compression '" + compression + "', expected zlib");
    const long long runs = detail::read_integer_attr(root.get(), "/", "runs");
    if (runs < 0 || runs > (1LL << 40)) throw Hdf5Error(fmt::format("/: runs is {}", runs));
    const auto rows = static_cast<hsize_t>(runs);
    std::vector<std::vector<std::uint64_t>> cols;
    for (const char* name : kU64Columns) cols.push_back(read_u64_column(file.get(), name, rows, "/"));
    std::vector<std::string> sha = read_sha_column(file.get(), rows, "/");
    const std::uint64_t length = images_length(file.get(), "/");
    std::uint64_t end = 0;
    entries_.resize(static_cast<std::size_t>(rows));
    for (std::size_t i = 0; i < entries_.size(); ++i) {
      PackEntry& e = entries_[i];
      e.seed = cols[0][i];
      e.offset = cols[1][i];
      e.size = cols[2][i];
      e.image_size = cols[3][i];
      e.sha256 = std::move(sha[i]);
      if (i > 0 && e.seed <= entries_[i - 1].seed)
        throw Hdf5Error(fmt::format("row {}: seed {} after seed {} (the index is sorted by seed, each once)", i, e.seed,
                                    entries_[i - 1].seed));
      if (e.offset < end || e.size > length || e.offset > length - e.size)
        throw Hdf5Error(fmt::format("row {} (seed {}): bytes {}+{} overlap the previous run or leave 'images' ({} bytes)",
                                    i, e.seed, e.offset, e.size, length));
      end = e.offset + e.size;
    }
  } catch (const std::exception& e) {
    throw RunError(fmt::format("{}: not an scl run pack: {}", path_, e.what()));
  }
}

const PackEntry* RunPack::find(std::uint64_t seed) const {
  const auto it = std::lower_bound(entries_.begin(), entries_.end(), seed,
                                   [](const PackEntry& e, std::uint64_t s) { return e.seed < s; });
  return it != entries_.end() && it->seed == seed ? &*it : nullptr;
}

std::vector<std::string> RunPack::verify() const {
  std::vector<std::string> why(entries_.size());
  std::size_t i = 0;
  try {
    std::vector<unsigned char> block;
    while (i < entries_.size()) {
      // Entries i .. j-1 in one read spanning at most kReadBlock bytes (one entry if larger).
      const std::uint64_t first = entries_[i].offset;
      std::size_t j = i + 1;
      while (j < entries_.size() && entries_[j].offset + entries_[j].size - first <= kReadBlock) ++j;
      const std::uint64_t span = entries_[j - 1].offset + entries_[j - 1].size - first;
      block.resize(static_cast<std::size_t>(span));
      {
        const std::lock_guard<std::mutex> lock(detail::library_mutex());
        const detail::SilenceErrors silence;
        Handle file = detail::open_checked_file(path_);
        read_images(file.get(), first, span, block.data(), "/");
      }
      for (; i < j; ++i) {
        const PackEntry& e = entries_[i];
        if (sha_of(block.data() + (e.offset - first), static_cast<std::size_t>(e.size)) != e.sha256)
          why[i] = fmt::format("seed {}: sha256 mismatch: the packed run's bytes were modified", e.seed);
      }
    }
  } catch (const std::exception& e) {
    for (; i < why.size(); ++i) why[i] = fmt::format("seed {}: cannot read: {}", entries_[i].seed, e.what());
  }
  return why;
}

PackedRun RunPack::stored(const PackEntry& entry) const {
  PackedRun run;
  run.seed = entry.seed;
  run.image_size = entry.image_size;
  run.sha256 = entry.sha256;
  run.stored.resize(static_cast<std::size_t>(entry.size));
  try {
    const std::lock_guard<std::mutex> lock(detail::library_mutex());
    const detail::SilenceErrors silence;
    Handle file = detail::open_checked_file(path_);
    read_images(file.get(), entry.offset, entry.size, run.stored.data(), "/");
  } catch (const std::exception& e) {
    throw RunError(fmt::format("{}: seed {}: cannot read: {}", path_, entry.seed, e.what()));
  }
  if (sha_of(run.stored.data(), run.stored.size()) != entry.sha256)
    throw RunError(fmt::format("{}: seed {}: sha256 mismatch: the packed run's bytes were modified", path_, entry.seed));
  return run;
}

std::vector<unsigned char> RunPack::image(const PackEntry& entry) const {
  const PackedRun run = stored(entry);
  // deflate expands at most ~1032:1: a larger image_size is damage, not a file to allocate.
  if (entry.image_size > entry.size * 1032 + 1024 || entry.image_size > ULONG_MAX)
    throw RunError(fmt::format("{}: seed {}: image_size {} is not plausible for {} stored bytes", path_, entry.seed,
                               entry.image_size, entry.size));
  std::vector<unsigned char> image(static_cast<std::size_t>(entry.image_size));
  uLongf size = static_cast<uLongf>(image.size());
  const int rc = uncompress(image.data(), &size, run.stored.data(), static_cast<uLong>(run.stored.size()));
  if (rc != Z_OK || size != image.size())
    throw RunError(fmt::format("{}: seed {}: cannot decompress the packed run (zlib error {}, {} of {} bytes)", path_,
                               entry.seed, rc, size, image.size()));
  return image;
}

void write_pack(const std::string& path, const std::string& config_name, const std::string& version,
                const RunPack* old, const std::vector<std::size_t>& keep, const std::vector<PackedRun>& added) {
  const std::string tmp = fmt::format("{}.tmp.{}", path, ::getpid());
  const auto fail = [&](const std::string& why) -> RunError {
    ::unlink(tmp.c_str());
    return RunError(fmt::format("{}: cannot write run pack: {}", path, why));
  };
  // The rows in seed order: (seed, old index or -1, added index or -1).
  struct Row {
    std::uint64_t seed;
    const PackEntry* kept;
    const PackedRun* fresh;
  };
  std::vector<Row> rows;
  rows.reserve(keep.size() + added.size());
  for (std::size_t k : keep) {
    if (old == nullptr || k >= old->entries().size()) throw fail("internal: kept entry out of range");
    rows.push_back({old->entries()[k].seed, &old->entries()[k], nullptr});
  }
  for (const PackedRun& r : added) rows.push_back({r.seed, nullptr, &r});
  std::sort(rows.begin(), rows.end(), [](const Row& a, const Row& b) { return a.seed < b.seed; });
  for (std::size_t i = 1; i < rows.size(); ++i)
    if (rows[i].seed == rows[i - 1].seed) throw fail(fmt::format("internal: seed {} twice", rows[i].seed));
  const auto n = static_cast<hsize_t>(rows.size());
  std::vector<std::uint64_t> seed(rows.size()), offset(rows.size()), size(rows.size()), image_size(rows.size());
  std::string sha;
  sha.reserve(rows.size() * kShaLength);
  std::uint64_t total = 0;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const Row& r = rows[i];
    seed[i] = r.seed;
    offset[i] = total;
    size[i] = r.kept ? r.kept->size : r.fresh->stored.size();
    image_size[i] = r.kept ? r.kept->image_size : r.fresh->image_size;
    const std::string& s = r.kept ? r.kept->sha256 : r.fresh->sha256;
    if (s.size() != kShaLength) throw fail("internal: a sha256 that is not 64 digits");
    sha += s;
    total += size[i];
  }

  // The reservation (see ResultStream): the bytes plus the index and a margin for the metadata,
  // made on the new file before libhdf5 writes into it, so that a full disk is refused here.
  const std::uint64_t reserve = total + n * (4 * 8 + kShaLength) + (std::uint64_t{64} << 10);
  if (const std::uint64_t limit = detail::file_size_limit(); reserve > limit)
    throw RunError(fmt::format("{}: cannot write run pack: reserve {} bytes for {}: {} (RLIMIT_FSIZE is {} bytes)",
                               path, reserve, tmp, error_text(EFBIG), limit));
  try {
    const std::lock_guard<std::mutex> lock(detail::library_mutex());
    const detail::SilenceErrors silence;
    Handle fcpl = checked(H5Pcreate(H5P_FILE_CREATE), H5Pclose, "create file creation property list");
    check(H5Pset_obj_track_times(fcpl.get(), false), "disable root group timestamps");
    Handle fapl = checked(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "create file access property list");
    check(H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG), "set file close degree");
    check(H5Pset_fapl_sec2(fapl.get()), "set file driver");
    Handle file = checked(H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()), H5Fclose, "create " + tmp);
    {
      const int fd = ::open(tmp.c_str(), O_WRONLY | O_CLOEXEC);
      if (fd < 0) throw Hdf5Error(fmt::format("open {}: {}", tmp, error_text(errno)));
      if (const int err = detail::reserve_space(fd, reserve); err != 0) {
        ::close(fd);
        file.close();
        throw Hdf5Error(fmt::format("reserve {} bytes for {}: {}", reserve, tmp, error_text(err)));
      }
      ::close(fd);
    }
    Handle in;  // the old pack, opened once for the kept runs
    if (!keep.empty()) in = detail::open_checked_file(old->path());
    Handle root = checked(H5Gopen2(file.get(), "/", H5P_DEFAULT), H5Gclose, "open root group");
    write_int_attr(root.get(), "scl_pack", kPackFormat);
    write_string_attr(root.get(), "scl_version", version);
    write_string_attr(root.get(), "config_name", config_name);
    write_int_attr(root.get(), "runs", static_cast<long long>(n));
    write_string_attr(root.get(), "compression", "zlib");
    const std::vector<std::uint64_t>* u64[] = {&seed, &offset, &size, &image_size};
    for (std::size_t c = 0; c < std::size(kU64Columns); ++c) {
      Handle set = create_dataset(file.get(), kU64Columns[c], H5T_STD_U64LE, n);
      if (n > 0)
        check(H5Dwrite(set.get(), H5T_NATIVE_UINT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, u64[c]->data()),
              fmt::format("write dataset '{}'", kU64Columns[c]));
    }
    {
      Handle type = checked(H5Tcopy(H5T_C_S1), H5Tclose, "sha256 type");
      check(H5Tset_size(type.get(), kShaLength), "sha256 type");
      check(H5Tset_strpad(type.get(), H5T_STR_NULLPAD), "sha256 type");
      Handle set = create_dataset(file.get(), "sha256", type.get(), n);
      if (n > 0) check(H5Dwrite(set.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, sha.data()), "write dataset 'sha256'");
    }
    {
      Handle set = create_dataset(file.get(), "images", H5T_STD_U8LE, total);
      Handle space = checked(H5Dget_space(set.get()), H5Sclose, "images space");
      // The kept runs are copied a run at a time (checked against their sha256 on the way).
      for (std::size_t i = 0; i < rows.size(); ++i) {
        if (size[i] == 0) continue;
        PackedRun copy;
        const std::vector<unsigned char>* bytes = nullptr;
        if (rows[i].kept) {
          copy.stored.resize(static_cast<std::size_t>(size[i]));
          read_images(in.get(), rows[i].kept->offset, size[i], copy.stored.data(), old->path());
          if (sha_of(copy.stored.data(), copy.stored.size()) != rows[i].kept->sha256)
            throw Hdf5Error(fmt::format("{}: seed {}: sha256 mismatch: the packed run's bytes were modified",
                                        old->path(), rows[i].seed));
          bytes = &copy.stored;
        } else {
          bytes = &rows[i].fresh->stored;
        }
        const hsize_t start[1] = {offset[i]}, count[1] = {size[i]};
        check(H5Sselect_hyperslab(space.get(), H5S_SELECT_SET, start, nullptr, count, nullptr), "select images");
        Handle mem = checked(H5Screate_simple(1, count, nullptr), H5Sclose, "images memory space");
        check(H5Dwrite(set.get(), H5T_NATIVE_UCHAR, mem.get(), space.get(), H5P_DEFAULT, bytes->data()),
              "write dataset 'images'");
      }
    }
    root.close();
    check(file.close(), "close " + tmp);
  } catch (const std::exception& e) {
    throw fail(e.what());
  }
  // Durable before it replaces the old pack; the reservation beyond the end released.
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CLOEXEC);
  if (fd < 0) throw fail(fmt::format("open {}: {}", tmp, error_text(errno)));
  detail::release_space(fd);
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    throw fail(fmt::format("fsync {}: {}", tmp, error_text(err)));
  }
  ::close(fd);
  if (std::rename(tmp.c_str(), path.c_str()) != 0) throw fail(fmt::format("rename from {}: {}", tmp, error_text(errno)));
}

}  // namespace scl::io
