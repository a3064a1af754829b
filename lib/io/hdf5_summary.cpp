// read_summary: the root attributes and per-stage metrics of a result file (hdf5_writer.hpp).
#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <map>
#include <new>
#include <system_error>
#include <vector>

#include "common/error.hpp"
#include "common/sha256.hpp"
#include "io/hdf5_handle.hpp"
#include "io/hdf5_writer.hpp"

namespace scl::io {
namespace {

using detail::check;
using detail::checked;
using detail::Handle;
using detail::Hdf5Error;

/// Opens attribute `name` of `obj` (at `where`) and checks that it is a scalar of `type_class`.
Handle open_scalar_attr(hid_t obj, const std::string& where, const char* name,
                        H5T_class_t type_class, const char* expected) {
  const std::string what = fmt::format("{}: attribute '{}'", where, name);
  const htri_t exists = H5Aexists(obj, name);
  if (exists < 0) detail::fail(what);
  if (exists == 0) throw Hdf5Error(what + " is missing");
  Handle attr = checked(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose, what);
  Handle type = checked(H5Aget_type(attr.get()), H5Tclose, what);
  Handle space = checked(H5Aget_space(attr.get()), H5Sclose, what);
  if (H5Tget_class(type.get()) != type_class || H5Sget_simple_extent_npoints(space.get()) != 1) {
    throw Hdf5Error(fmt::format("{}: expected a scalar {}", what, expected));
  }
  return attr;
}

long long read_integer(hid_t obj, const std::string& where, const char* name) {
  Handle attr = open_scalar_attr(obj, where, name, H5T_INTEGER, "integer");
  long long value = 0;
  check(H5Aread(attr.get(), H5T_NATIVE_LLONG, &value),
        fmt::format("{}: read attribute '{}'", where, name));
  return value;
}

std::uint64_t read_unsigned(hid_t obj, const std::string& where, const char* name) {
  Handle attr = open_scalar_attr(obj, where, name, H5T_INTEGER, "integer");
  std::uint64_t value = 0;
  check(H5Aread(attr.get(), H5T_NATIVE_UINT64, &value),
        fmt::format("{}: read attribute '{}'", where, name));
  return value;
}

double read_double(hid_t obj, const std::string& where, const char* name) {
  Handle attr = open_scalar_attr(obj, where, name, H5T_FLOAT, "float");
  double value = 0.0;
  check(H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &value),
        fmt::format("{}: read attribute '{}'", where, name));
  return value;
}

/// Variable-length (as written by write_hdf5) or fixed-length string.
std::string read_string(hid_t obj, const std::string& where, const char* name) {
  Handle attr = open_scalar_attr(obj, where, name, H5T_STRING, "string");
  const std::string what = fmt::format("{}: read attribute '{}'", where, name);
  Handle file_type = checked(H5Aget_type(attr.get()), H5Tclose, what);
  Handle mem_type = checked(H5Tcopy(H5T_C_S1), H5Tclose, what);
  check(H5Tset_cset(mem_type.get(), H5Tget_cset(file_type.get())), what);
  const htri_t variable = H5Tis_variable_str(file_type.get());
  if (variable < 0) detail::fail(what);
  if (variable > 0) {
    check(H5Tset_size(mem_type.get(), H5T_VARIABLE), what);
    char* text = nullptr;
    check(H5Aread(attr.get(), mem_type.get(), &text), what);
    std::string value = text != nullptr ? text : "";
    H5free_memory(text);
    return value;
  }
  const std::size_t size = H5Tget_size(file_type.get());
  check(H5Tset_size(mem_type.get(), size + 1), what);
  check(H5Tset_strpad(mem_type.get(), H5T_STR_NULLTERM), what);
  std::vector<char> buffer(size + 1, '\0');
  check(H5Aread(attr.get(), mem_type.get(), buffer.data()), what);
  return std::string(buffer.data());
}

// ---------------------------------------------------------------------------------------------
// A read-only file driver that checks global heap collections before libhdf5 parses them.
//
// Variable-length strings (every string attribute write_hdf5 writes) live in global heap
// collections ("GCOL"). libhdf5 1.10.8 parses a whole collection when it first reads from it
// (H5HG__cache_heap_deserialize) and steps from object to object by each object's size field
// without checking it: a free-space object of size 0 never advances (an endless loop inside
// H5Aread, found by fuzz_hdf5_summary: tests/data/fuzz-corpus/crashes/fuzz_hdf5_summary/), and a
// size that runs past the collection makes it read outside its buffer. A collection written by
// libhdf5 is tiled exactly by its objects, so anything else is corruption. libhdf5 reads a
// collection's first bytes as raw data (H5FD_MEM_DRAW: "treat global heap as raw data"), and
// read_summary reads no dataset, so this driver checks the whole collection whenever a raw read
// starts with the collection signature, and fails that read if the collection is corrupt. Only
// collections that libhdf5 is about to parse are checked, none of the file's other bytes.
// Otherwise the driver is sec2 reduced to reading (pread, zeros past the end of the file).

struct CheckedFile {
  H5FD_t base;  // first: libhdf5 treats a CheckedFile* as an H5FD_t*
  int fd{-1};
  haddr_t eoa{0};
  haddr_t eof{0};
  dev_t device{0};
  ino_t inode{0};
};

void push_error(const std::string& message) {
  H5Epush2(H5E_DEFAULT, __FILE__, "scl_checked_read", __LINE__, H5E_ERR_CLS, H5E_VFL,
           H5E_READERROR, "%s", message.c_str());
}

/// Reads [addr, addr + size) into buf, zeros past the end of the file (as sec2 does).
bool read_at(int fd, haddr_t addr, std::size_t size, unsigned char* buf) {
  while (size > 0) {
    const ssize_t n = ::pread(fd, buf, size, static_cast<off_t>(addr));
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    if (n == 0) {
      std::memset(buf, 0, size);
      return true;
    }
    buf += n;
    addr += static_cast<haddr_t>(n);
    size -= static_cast<std::size_t>(n);
  }
  return true;
}

std::uint64_t little_endian(const unsigned char* p, int bytes) {
  std::uint64_t v = 0;
  for (int i = bytes - 1; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

/// Why the collection at `addr` (whose header is `header`) would make libhdf5 loop or read out
/// of bounds; empty if it is sound. Steps through the object headers as libhdf5 does: objects
/// are padded to 8 bytes, the free space (index 0) is not; a remainder too small for an object
/// header is free space. Lengths are 8 bytes, libhdf5's default and what write_hdf5 writes; a
/// file with other sizes fails elsewhere or has no matching signature layout.
std::string corrupt_collection(const CheckedFile& file, haddr_t addr, const unsigned char* header) {
  constexpr std::uint64_t kHeader = 4 + 1 + 3 + 8;        // signature, version, reserved, size
  constexpr std::uint64_t kObjectHeader = 2 + 2 + 4 + 8;  // index, references, reserved, size
  const auto at = [&](const std::string& why) {
    return fmt::format("corrupt global heap collection at byte {}: {}", addr, why);
  };
  const std::uint64_t collection = little_endian(header + 8, 8);
  if (addr > file.eof || collection > file.eof - addr)
    return at(fmt::format("size {} runs past the end of the file", collection));
  unsigned char object_header[kObjectHeader];
  for (std::uint64_t pos = kHeader; pos < collection;) {
    if (collection - pos < kObjectHeader) break;  // too small for an object: free space
    if (!read_at(file.fd, addr + pos, kObjectHeader, object_header))
      return at(fmt::format("read error: {}", std::generic_category().message(errno)));
    const std::uint64_t index = little_endian(object_header, 2);
    const std::uint64_t object = little_endian(object_header + 8, 8);
    std::uint64_t need = object;
    if (index > 0) {
      if (object > collection) return at(fmt::format("object {} of size {} does not fit", index, object));
      need = kObjectHeader + (object + 7) / 8 * 8;
    }
    if (need == 0)
      return at(fmt::format("free space of size 0 at byte {} (libhdf5 would loop)", addr + pos));
    if (need > collection - pos)
      return at(fmt::format("object {} at byte {} runs past the collection", index, addr + pos));
    pos += need;
  }
  return {};
}

H5FD_t* checked_open(const char* name, unsigned flags, hid_t /*fapl*/, haddr_t /*maxaddr*/) {
  if ((flags & H5F_ACC_RDWR) != 0) {
    push_error("the checked driver is read-only");
    return nullptr;
  }
  const int fd = ::open(name, O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    push_error(fmt::format("{}: {}", name, std::generic_category().message(errno)));
    return nullptr;
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    push_error(fmt::format("{}: {}", name, std::generic_category().message(errno)));
    ::close(fd);
    return nullptr;
  }
  auto* file = new (std::nothrow) CheckedFile{};
  if (file == nullptr) {
    ::close(fd);
    return nullptr;
  }
  file->fd = fd;
  file->eof = static_cast<haddr_t>(st.st_size);
  file->device = st.st_dev;
  file->inode = st.st_ino;
  return &file->base;
}

herr_t checked_close(H5FD_t* f) {
  auto* file = reinterpret_cast<CheckedFile*>(f);
  const int status = ::close(file->fd);
  delete file;
  return status == 0 ? 0 : -1;
}

int checked_cmp(const H5FD_t* a, const H5FD_t* b) {
  const auto* x = reinterpret_cast<const CheckedFile*>(a);
  const auto* y = reinterpret_cast<const CheckedFile*>(b);
  if (x->device != y->device) return x->device < y->device ? -1 : 1;
  if (x->inode != y->inode) return x->inode < y->inode ? -1 : 1;
  return 0;
}

herr_t checked_query(const H5FD_t* /*f*/, unsigned long* flags) {
  *flags = H5FD_FEAT_ACCUMULATE_METADATA | H5FD_FEAT_DATA_SIEVE;
  return 0;
}

haddr_t checked_get_eoa(const H5FD_t* f, H5FD_mem_t /*type*/) {
  return reinterpret_cast<const CheckedFile*>(f)->eoa;
}

herr_t checked_set_eoa(H5FD_t* f, H5FD_mem_t /*type*/, haddr_t addr) {
  reinterpret_cast<CheckedFile*>(f)->eoa = addr;
  return 0;
}

haddr_t checked_get_eof(const H5FD_t* f, H5FD_mem_t /*type*/) {
  return reinterpret_cast<const CheckedFile*>(f)->eof;
}

herr_t checked_get_handle(H5FD_t* f, hid_t /*fapl*/, void** handle) {
  *handle = &reinterpret_cast<CheckedFile*>(f)->fd;
  return 0;
}

herr_t checked_read(H5FD_t* f, H5FD_mem_t type, hid_t /*dxpl*/, haddr_t addr, size_t size,
                    void* buffer) {
  const auto* file = reinterpret_cast<const CheckedFile*>(f);
  auto* buf = static_cast<unsigned char*>(buffer);
  if (!read_at(file->fd, addr, size, buf)) {
    push_error(fmt::format("read at byte {}: {}", addr, std::generic_category().message(errno)));
    return -1;
  }
  if (type == H5FD_MEM_DRAW && size >= 16 && std::memcmp(buf, "GCOL", 4) == 0 && buf[4] == 1) {
    const std::string why = corrupt_collection(*file, addr, buf);
    if (!why.empty()) {
      push_error(why);
      return -1;
    }
  }
  return 0;
}

herr_t checked_write(H5FD_t* /*f*/, H5FD_mem_t /*type*/, hid_t /*dxpl*/, haddr_t /*addr*/,
                     size_t /*size*/, const void* /*buffer*/) {
  push_error("the checked driver is read-only");
  return -1;
}

const H5FD_class_t kCheckedDriver = {
    "scl_checked",                                          // name
    (static_cast<haddr_t>(1) << (8 * sizeof(off_t) - 1)) - 1,  // maxaddr
    H5F_CLOSE_WEAK,                                         // fc_degree
    nullptr, nullptr, nullptr, nullptr,                     // terminate, sb_size/encode/decode
    0, nullptr, nullptr, nullptr,                           // fapl
    0, nullptr, nullptr,                                    // dxpl
    checked_open, checked_close, checked_cmp, checked_query,
    nullptr, nullptr, nullptr,                              // get_type_map, alloc, free
    checked_get_eoa, checked_set_eoa, checked_get_eof, checked_get_handle,
    checked_read, checked_write,
    nullptr, nullptr, nullptr, nullptr,                     // flush, truncate, lock, unlock
    H5FD_FLMAP_DICHOTOMY,
};

/// The driver's ID, registered once (callers hold the library mutex).
hid_t checked_driver() {
  static const hid_t id = H5FDregister(&kCheckedDriver);
  if (id < 0) detail::fail("register the checked file driver");
  return id;
}

Handle open_group(hid_t parent, const std::string& name, const std::string& path) {
  const htri_t exists = H5Lexists(parent, name.c_str(), H5P_DEFAULT);
  if (exists < 0) detail::fail(path);
  if (exists == 0) throw Hdf5Error(path + " is missing");
  return checked(H5Gopen2(parent, name.c_str(), H5P_DEFAULT), H5Gclose, path + ": open group");
}

/// A result file opened read-only through the checked driver (see checked_driver()).
Handle open_checked(const std::string& file_path) {
  Handle fapl = checked(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "create file access property list");
  check(H5Pset_driver(fapl.get(), checked_driver(), nullptr), "set the checked file driver");
  check(H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG), "set file close degree");
  return checked(H5Fopen(file_path.c_str(), H5F_ACC_RDONLY, fapl.get()), H5Fclose, "open file");
}

RunSummary read_file(const std::string& file_path) {
  Handle file = open_checked(file_path);
  Handle root = checked(H5Gopen2(file.get(), "/", H5P_DEFAULT), H5Gclose, "open root group");

  RunSummary summary;
  read_string(root.get(), "/", "scl_version");  // identifies the file as an scl result
  summary.seed = read_unsigned(root.get(), "/", "seed");
  summary.config_name = read_string(root.get(), "/", "config_name");
  summary.complete = read_integer(root.get(), "/", "complete") != 0;
  if (H5Aexists(root.get(), "config_sha256") > 0)
    summary.config_sha256 = read_string(root.get(), "/", "config_sha256");
  if (H5Aexists(root.get(), "data_sha256") > 0)
    summary.data_sha256 = read_string(root.get(), "/", "data_sha256");
  if (H5Aexists(root.get(), "record_level") > 0)
    summary.record_level = read_string(root.get(), "/", "record_level");
  const long long count = read_integer(root.get(), "/", "stage_count");
  if (count < 0) throw Hdf5Error(fmt::format("/: stage_count is {}, expected >= 0", count));

  Handle stages = open_group(root.get(), "stages", "/stages");
  for (long long i = 0; i < count; ++i) {
    const std::string name = std::to_string(i);
    const std::string where = "/stages/" + name;
    Handle g = open_group(stages.get(), name, where);
    StageSummary s;
    s.name = read_string(g.get(), where, "name");
    s.stabilising = read_integer(g.get(), where, "stabilising") != 0;
    s.gain_error = read_double(g.get(), where, "gain_error");
    if (H5Aexists(g.get(), "cost_suboptimality") > 0)
      s.cost_suboptimality = read_double(g.get(), where, "cost_suboptimality");
    s.fss_entries = read_integer(g.get(), where, "fss_entries");
    s.interventions = read_integer(g.get(), where, "interventions");
    if (H5Aexists(g.get(), "fss_entries_unfiltered") > 0)
      s.fss_entries_unfiltered = read_integer(g.get(), where, "fss_entries_unfiltered");
    if (H5Aexists(g.get(), "fss_entries_certified") > 0)
      s.fss_entries_certified = read_integer(g.get(), where, "fss_entries_certified");
    s.tracking_rmse = read_double(g.get(), where, "tracking_rmse");
    s.wall_seconds = read_double(g.get(), where, "wall_seconds");
    if (H5Aexists(g.get(), "diverged") > 0)
      s.diverged = read_integer(g.get(), where, "diverged") != 0;
    if (H5Aexists(g.get(), "steps") > 0 && H5Aexists(g.get(), "dt") > 0)
      s.sim_time = static_cast<double>(read_integer(g.get(), where, "steps")) *
                   read_double(g.get(), where, "dt");
    const auto optional_count = [&](const char* attribute, long long* value) {
      if (H5Aexists(g.get(), attribute) > 0) *value = read_integer(g.get(), where, attribute);
    };
    optional_count("updates_accepted", &s.updates_accepted);
    optional_count("rejected_rank_deficient", &s.rejected_rank_deficient);
    optional_count("rejected_ill_conditioned", &s.rejected_ill_conditioned);
    optional_count("rejected_non_finite", &s.rejected_non_finite);
    optional_count("rejected_singular_H_uu", &s.rejected_singular_huu);
    optional_count("rejected_indefinite_H_uu", &s.rejected_indefinite_huu);
    optional_count("filter_approve", &s.filter_approve);
    optional_count("filter_suggest", &s.filter_suggest);
    optional_count("filter_backup", &s.filter_backup);
    optional_count("filter_last_resort", &s.filter_last_resort);
    if (H5Aexists(g.get(), "record_level") > 0)
      s.record_level = read_string(g.get(), where, "record_level");
    optional_count("record_every", &s.record_every);
    summary.stages.push_back(std::move(s));
  }
  return summary;
}

herr_t collect_link(hid_t /*group*/, const char* name, const H5L_info_t* info, void* data) {
  if (info->type == H5L_TYPE_HARD) static_cast<std::vector<std::string>*>(data)->push_back(name);
  return 0;
}

/// "" if the datasets' digest equals data_sha256, else why not.
std::string verify_file(const std::string& file_path) {
  Handle file = open_checked(file_path);
  Handle root = checked(H5Gopen2(file.get(), "/", H5P_DEFAULT), H5Gclose, "open root group");
  if (H5Aexists(root.get(), "data_sha256") <= 0)
    return "no data_sha256 attribute (a file written before integrity digests)";
  const std::string expected = read_string(root.get(), "/", "data_sha256");
  struct stat st {};
  if (::stat(file_path.c_str(), &st) != 0) detail::fail(file_path + ": stat");
  const auto file_bytes = static_cast<std::uint64_t>(st.st_size);
  std::vector<std::string> names;
  check(H5Lvisit(root.get(), H5_INDEX_NAME, H5_ITER_INC, collect_link, &names), "list objects");
  std::map<std::string, std::string> digests;
  std::vector<unsigned char> buffer;
  for (const std::string& name : names) {
    const std::string path = "/" + name;
    Handle object = checked(H5Oopen(root.get(), name.c_str(), H5P_DEFAULT), H5Oclose, path + ": open");
    if (H5Iget_type(object.get()) != H5I_DATASET) continue;
    Handle space = checked(H5Dget_space(object.get()), H5Sclose, path + ": dataspace");
    const int rank = H5Sget_simple_extent_ndims(space.get());
    if (rank < 0 || rank > H5S_MAX_RANK) detail::fail(path + ": dataspace rank");
    std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
    if (H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr) < 0) detail::fail(path + ": extents");
    Handle type = checked(H5Dget_type(object.get()), H5Tclose, path + ": type");
    const H5T_class_t type_class = H5Tget_class(type.get());
    if (type_class != H5T_INTEGER && type_class != H5T_FLOAT)
      return path + ": not a numeric dataset (scl writes numbers only)";
    Handle native = checked(H5Tget_native_type(type.get(), H5T_DIR_DEFAULT), H5Tclose, path + ": type");
    std::uint64_t count = 1;
    for (hsize_t d : dims) count = d == 0 ? 0 : (count > UINT64_MAX / d ? UINT64_MAX : count * d);
    const std::size_t size = H5Tget_size(native.get());
    // A damaged extent larger than the file could hold is reported, not read: the file's bytes,
    // times deflate's largest ratio (1032) for a compressed (chunked, filtered) dataset.
    Handle dcpl = checked(H5Dget_create_plist(object.get()), H5Pclose, path + ": creation properties");
    const bool filtered = H5Pget_nfilters(dcpl.get()) > 0;
    const std::uint64_t room = filtered ? file_bytes * 1032 + 4096 : file_bytes;
    if (count > room / std::max<std::size_t>(1, size))
      return fmt::format("{}: {} elements do not fit in a file of {} bytes", path, count, file_bytes);
    // Read in blocks of rows (streamed files hold series of any length).
    Sha256 digest;
    detail::digest_u64(digest, static_cast<std::uint64_t>(rank));
    for (hsize_t d : dims) detail::digest_u64(digest, d);
    if (rank == 0) {
      buffer.resize(size);
      check(H5Dread(object.get(), native.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer.data()),
            path + ": read dataset");
      digest.update(buffer.data(), size);
    } else if (count > 0) {
      const std::uint64_t row_bytes = count / dims[0] * size;
      const hsize_t block = std::max<hsize_t>(1, (hsize_t{8} << 20) / std::max<std::uint64_t>(1, row_bytes));
      buffer.resize(static_cast<std::size_t>(std::min<hsize_t>(block, dims[0]) * row_bytes));
      Handle file_space = checked(H5Dget_space(object.get()), H5Sclose, path + ": dataspace");
      for (hsize_t first = 0; first < dims[0]; first += block) {
        std::vector<hsize_t> start(dims.size(), 0), rows = dims;
        start[0] = first;
        rows[0] = std::min(block, dims[0] - first);
        check(H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start.data(), nullptr, rows.data(), nullptr),
              path + ": select rows");
        Handle mem_space = checked(H5Screate_simple(rank, rows.data(), nullptr), H5Sclose, path + ": dataspace");
        check(H5Dread(object.get(), native.get(), mem_space.get(), file_space.get(), H5P_DEFAULT, buffer.data()),
              path + ": read dataset");
        digest.update(buffer.data(), static_cast<std::size_t>(rows[0] * row_bytes));
      }
    }
    digests[path] = digest.hex();
  }
  if (detail::combine_digests(digests) != expected)
    return "data_sha256 mismatch: the datasets were modified or damaged";
  return {};
}

}  // namespace

namespace detail {

Handle open_checked_file(const std::string& path) { return open_checked(path); }
std::string read_string_attr(hid_t obj, const std::string& where, const char* name) {
  return read_string(obj, where, name);
}
long long read_integer_attr(hid_t obj, const std::string& where, const char* name) {
  return read_integer(obj, where, name);
}

}  // namespace detail

std::string verify_result(const std::string& path) {
  try {
    const std::lock_guard<std::mutex> lock(detail::library_mutex());
    const detail::SilenceErrors silence;
    return verify_file(path);
  } catch (const std::exception& e) {  // Hdf5Error, bad_alloc
    return fmt::format("not a readable scl result: {}", e.what());
  }
}

RunSummary read_summary(const std::string& path) {
  try {
    const std::lock_guard<std::mutex> lock(detail::library_mutex());
    const detail::SilenceErrors silence;
    return read_file(path);
  } catch (const Hdf5Error& e) {
    throw RunError(fmt::format("{}: not an scl result: {}", path, e.what()));
  }
}

}  // namespace scl::io
