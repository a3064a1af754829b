// libFuzzer target: bytes -> result file -> scl::io::read_summary. The reader's contract
// (hdf5_writer.hpp) is that a bad file throws scl::RunError; any other exception, a crash or a
// sanitizer report is a bug.
//
// Two input formats, told apart by the first bytes:
//  * raw: an input that starts with the HDF5 signature "\x89HDF\r\n\x1a\n" is written verbatim
//    to the temporary file. This drives libhdf5's own parser over corrupt files. libhdf5 is the
//    uninstrumented Debian build, so libFuzzer gets no coverage from inside it, and crashes in it
//    are HDF5 bugs (1.10.x has many known ones), not ours; where lib/io can keep libhdf5 away
//    from one it does (the global heap loop: read_summary's file driver in
//    lib/io/hdf5_summary.cpp). SCL_FUZZ_HDF5_RAW=0 in the environment skips these inputs
//    (scripts/fuzz does that by default when fuzzing, and replays the reproducers in
//    tests/data/fuzz-corpus/crashes/fuzz_hdf5_summary/ in raw mode).
//  * recipe: any other input is decoded (FuzzedDataProvider) into a well-formed HDF5 file built
//    with the HDF5 API: every attribute read_summary reads present or missing, of the expected or
//    a wrong type class, size, byte order or shape, with arbitrary values; /stages and the
//    stage groups present, missing, datasets, soft, dangling or external links; a user block;
//    old or new object-header formats. This reaches every branch of read_summary without
//    tripping over HDF5's parser bugs. Exhausted input means "as write_hdf5 would write it", so
//    the empty input is a valid file with no stages.
//    Oracle beyond "no crash": when the recipe made everything as write_hdf5 does, read_summary
//    must succeed and return exactly the values written.
// Both formats: read_summary must leave no HDF5 identifier open (files, groups, attributes,
// datatypes, dataspaces, property lists), checked by H5Inmembers. LeakSanitizer cannot see such
// leaks, since HDF5's ID table still references the objects.
#include <fuzzer/FuzzedDataProvider.h>
#include <hdf5.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "common/error.hpp"
#include "io/hdf5_writer.hpp"

namespace {

std::string g_path;  // the temporary file, one per process
bool g_raw = true;

/// Owns one HDF5 identifier (the builder's own; lib/io's Handle is internal to lib/io).
struct Id {
  hid_t id{H5I_INVALID_HID};
  herr_t (*closer)(hid_t){nullptr};
  Id() = default;
  Id(hid_t i, herr_t (*c)(hid_t)) : id(i), closer(c) {}
  Id(const Id&) = delete;
  Id& operator=(const Id&) = delete;
  Id(Id&& o) noexcept : id(o.id), closer(o.closer) { o.id = H5I_INVALID_HID; }
  Id& operator=(Id&& o) noexcept {
    std::swap(id, o.id);
    std::swap(closer, o.closer);
    return *this;
  }
  ~Id() {
    if (id >= 0 && closer != nullptr) closer(id);
  }
  bool ok() const { return id >= 0; }
};

enum class Want { kString, kInteger, kUnsigned, kDouble };

/// What a correctly written attribute holds (the oracle's expectation).
struct Value {
  std::string s;
  long long i{0};
  std::uint64_t u{0};
  double d{0.0};
};

[[noreturn]] void bug(const std::string& what) {
  std::fprintf(stderr, "fuzz_hdf5_summary: %s\n", what.c_str());
  std::abort();
}

/// A file type of a class chosen by the input (any class; usually a wrong one).
Id random_type(FuzzedDataProvider& in) {
  switch (in.ConsumeIntegralInRange<int>(0, 9)) {
    case 0: {  // variable-length string
      Id t(H5Tcopy(H5T_C_S1), H5Tclose);
      H5Tset_size(t.id, H5T_VARIABLE);
      H5Tset_cset(t.id, in.ConsumeBool() ? H5T_CSET_UTF8 : H5T_CSET_ASCII);
      return t;
    }
    case 1: {  // fixed-length string
      Id t(H5Tcopy(H5T_C_S1), H5Tclose);
      H5Tset_size(t.id, in.ConsumeIntegralInRange<std::size_t>(1, 40));
      const H5T_str_t pads[] = {H5T_STR_NULLTERM, H5T_STR_NULLPAD, H5T_STR_SPACEPAD};
      H5Tset_strpad(t.id, pads[in.ConsumeIntegralInRange<int>(0, 2)]);
      H5Tset_cset(t.id, in.ConsumeBool() ? H5T_CSET_UTF8 : H5T_CSET_ASCII);
      return t;
    }
    case 2: {
      const hid_t ints[] = {H5T_STD_I8LE,  H5T_STD_I16BE, H5T_STD_I32LE, H5T_STD_I64LE,
                            H5T_STD_I64BE, H5T_STD_U8LE,  H5T_STD_U32BE, H5T_STD_U64LE,
                            H5T_STD_U64BE};
      return Id(H5Tcopy(ints[in.ConsumeIntegralInRange<int>(0, 8)]), H5Tclose);
    }
    case 3: {
      const hid_t floats[] = {H5T_IEEE_F32LE, H5T_IEEE_F32BE, H5T_IEEE_F64LE, H5T_IEEE_F64BE};
      return Id(H5Tcopy(floats[in.ConsumeIntegralInRange<int>(0, 3)]), H5Tclose);
    }
    case 4:
      return Id(H5Tcopy(in.ConsumeBool() ? H5T_STD_B8LE : H5T_STD_B64LE), H5Tclose);
    case 5: {
      Id t(H5Tcreate(H5T_OPAQUE, in.ConsumeIntegralInRange<std::size_t>(1, 16)), H5Tclose);
      H5Tset_tag(t.id, "fuzz");
      return t;
    }
    case 6: {
      Id t(H5Tenum_create(H5T_NATIVE_INT), H5Tclose);
      int v = 0;
      H5Tenum_insert(t.id, "zero", &v);
      v = 1;
      H5Tenum_insert(t.id, "one", &v);
      return t;
    }
    case 7: {
      Id t(H5Tcreate(H5T_COMPOUND, 16), H5Tclose);
      H5Tinsert(t.id, "a", 0, H5T_STD_I64LE);
      H5Tinsert(t.id, "b", 8, H5T_IEEE_F64LE);
      return t;
    }
    case 8: {
      const hsize_t dims[] = {in.ConsumeIntegralInRange<hsize_t>(1, 3)};
      return Id(H5Tarray_create2(H5T_STD_I64LE, 1, dims), H5Tclose);
    }
    default:
      return Id(H5Tvlen_create(H5T_STD_I32LE), H5Tclose);
  }
}

/// A dataspace that is not a plain scalar (or is, by another route).
Id random_space(FuzzedDataProvider& in) {
  switch (in.ConsumeIntegralInRange<int>(0, 3)) {
    case 0:
      return Id(H5Screate(H5S_NULL), H5Sclose);
    case 1:
      return Id(H5Screate(H5S_SCALAR), H5Sclose);
    default: {
      const int rank = in.ConsumeIntegralInRange<int>(1, 3);
      hsize_t dims[3];
      for (int k = 0; k < rank; ++k) dims[k] = in.ConsumeIntegralInRange<hsize_t>(0, 3);
      return Id(H5Screate_simple(rank, dims, nullptr), H5Sclose);
    }
  }
}

/// Writes `npoints` elements of arbitrary content of `type` to `attr`.
void write_arbitrary(FuzzedDataProvider& in, hid_t attr, hid_t type, hssize_t npoints) {
  if (npoints <= 0) return;
  const auto n = static_cast<std::size_t>(npoints);
  if (H5Tget_class(type) == H5T_STRING && H5Tis_variable_str(type) > 0) {
    std::vector<std::string> text(n);
    std::vector<const char*> ptrs(n);
    for (std::size_t k = 0; k < n; ++k) {
      text[k] = in.ConsumeRandomLengthString(32);
      ptrs[k] = in.ConsumeBool() ? nullptr : text[k].c_str();
    }
    H5Awrite(attr, type, ptrs.data());
    return;
  }
  if (H5Tget_class(type) == H5T_VLEN) {
    std::vector<std::vector<int>> data(n);
    std::vector<hvl_t> vl(n);
    for (std::size_t k = 0; k < n; ++k) {
      data[k].resize(in.ConsumeIntegralInRange<std::size_t>(0, 3));
      for (int& x : data[k]) x = in.ConsumeIntegral<int>();
      vl[k].len = data[k].size();
      vl[k].p = data[k].empty() ? nullptr : data[k].data();
    }
    Id mem(H5Tvlen_create(H5T_NATIVE_INT), H5Tclose);
    H5Awrite(attr, mem.id, vl.data());
    return;
  }
  std::vector<std::uint8_t> bytes = in.ConsumeBytes<std::uint8_t>(n * H5Tget_size(type));
  bytes.resize(n * H5Tget_size(type), 0);
  H5Awrite(attr, type, bytes.data());  // memory type = file type: written as is
}

/// Attribute `name` of `obj`, written as write_hdf5 does (returns true and fills `expect`) or
/// missing, mistyped or misshaped as the input says.
bool put_attr(FuzzedDataProvider& in, hid_t obj, const char* name, Want want, Value* expect) {
  const int how = in.ConsumeIntegralInRange<int>(0, 7);
  if (how == 1) return false;  // missing
  if (how == 0 || how == 2) {  // the right type; how 2: a non-scalar dataspace
    Id type;
    hid_t mem = H5T_NATIVE_LLONG;
    switch (want) {
      case Want::kString:
        type = Id(H5Tcopy(H5T_C_S1), H5Tclose);
        H5Tset_size(type.id, H5T_VARIABLE);
        H5Tset_cset(type.id, H5T_CSET_UTF8);
        mem = type.id;
        break;
      case Want::kInteger:
        type = Id(H5Tcopy(H5T_STD_I64LE), H5Tclose);
        break;
      case Want::kUnsigned:
        type = Id(H5Tcopy(H5T_STD_U64LE), H5Tclose);
        mem = H5T_NATIVE_UINT64;
        break;
      case Want::kDouble:
        type = Id(H5Tcopy(H5T_IEEE_F64LE), H5Tclose);
        mem = H5T_NATIVE_DOUBLE;
        break;
    }
    Id space = how == 0 ? Id(H5Screate(H5S_SCALAR), H5Sclose) : random_space(in);
    Id attr(H5Acreate2(obj, name, type.id, space.id, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    if (!attr.ok()) return false;
    const hssize_t npoints = H5Sget_simple_extent_npoints(space.id);
    if (npoints <= 0) return false;
    const auto n = static_cast<std::size_t>(npoints);
    Value v;
    herr_t status = -1;
    switch (want) {
      case Want::kString: {
        v.s = in.ConsumeRandomLengthString(48);
        v.s = v.s.substr(0, v.s.find('\0'));  // a C string in HDF5
        std::vector<const char*> ptrs(n, v.s.c_str());
        status = H5Awrite(attr.id, mem, ptrs.data());
        break;
      }
      case Want::kInteger: {
        v.i = in.ConsumeIntegral<long long>();
        std::vector<long long> vals(n, v.i);
        status = H5Awrite(attr.id, mem, vals.data());
        break;
      }
      case Want::kUnsigned: {
        v.u = in.ConsumeIntegral<std::uint64_t>();
        std::vector<std::uint64_t> vals(n, v.u);
        status = H5Awrite(attr.id, mem, vals.data());
        break;
      }
      case Want::kDouble: {
        const std::uint64_t bits = in.ConsumeIntegral<std::uint64_t>();
        std::memcpy(&v.d, &bits, sizeof v.d);
        std::vector<double> vals(n, v.d);
        status = H5Awrite(attr.id, mem, vals.data());
        break;
      }
    }
    if (status < 0) return false;
    *expect = v;
    return how == 0;
  }
  Id type = random_type(in);
  if (!type.ok()) return false;
  Id space = how == 3 ? Id(H5Screate(H5S_SCALAR), H5Sclose) : random_space(in);
  Id attr(H5Acreate2(obj, name, type.id, space.id, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  if (!attr.ok()) return false;
  write_arbitrary(in, attr.id, type.id, H5Sget_simple_extent_npoints(space.id));
  return false;  // not what write_hdf5 writes (even if the class happens to match)
}

/// A few attributes that read_summary does not ask for (sometimes pushing the object into dense
/// attribute storage).
void put_junk(FuzzedDataProvider& in, hid_t obj) {
  const int count = in.ConsumeIntegralInRange<int>(0, 12);
  for (int k = 0; k < count; ++k) {
    const std::string name = "junk" + std::to_string(k) + in.ConsumeRandomLengthString(8);
    if (name.find('\0') != std::string::npos || name.find('.') == 0) continue;
    Id type = random_type(in);
    Id space = random_space(in);
    if (!type.ok() || !space.ok()) continue;
    Id attr(H5Acreate2(obj, name.c_str(), type.id, space.id, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    if (attr.ok()) write_arbitrary(in, attr.id, type.id, H5Sget_simple_extent_npoints(space.id));
  }
}

/// A link `name` in `parent` that is not a group (never what write_hdf5 writes).
void put_non_group(FuzzedDataProvider& in, hid_t parent, const char* name) {
  switch (in.ConsumeIntegralInRange<int>(0, 4)) {
    case 0: {
      Id space(H5Screate(H5S_SCALAR), H5Sclose);
      Id d(H5Dcreate2(parent, name, H5T_STD_I32LE, space.id, H5P_DEFAULT, H5P_DEFAULT,
                      H5P_DEFAULT),
           H5Dclose);
      break;
    }
    case 1:
      H5Lcreate_soft("/", parent, name, H5P_DEFAULT, H5P_DEFAULT);  // a cycle to the root
      break;
    case 2:
      H5Lcreate_soft("/nowhere", parent, name, H5P_DEFAULT, H5P_DEFAULT);  // dangling
      break;
    case 3:
      H5Lcreate_external("scl-fuzz-missing.h5", "/x", parent, name, H5P_DEFAULT, H5P_DEFAULT);
      break;
    default: {
      Id t(H5Tcopy(H5T_STD_I32LE), H5Tclose);
      H5Tcommit2(parent, name, t.id, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);  // named datatype
      break;
    }
  }
}

struct Expected {
  bool valid{true};  ///< everything as write_hdf5 writes it
  scl::io::RunSummary summary;
};

/// Builds the file at g_path from the recipe; false if the HDF5 API refused to create it. Clears
/// expect->valid as soon as anything differs from what write_hdf5 writes.
bool build(FuzzedDataProvider& in, Expected* expect) {
  Id fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
  Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  if (in.ConsumeIntegralInRange<int>(0, 3) == 3) H5Pset_userblock(fcpl.id, 512);
  const H5F_libver_t low[] = {H5F_LIBVER_EARLIEST, H5F_LIBVER_V18, H5F_LIBVER_V110};
  H5Pset_libver_bounds(fapl.id, low[in.ConsumeIntegralInRange<int>(0, 2)], H5F_LIBVER_LATEST);
  Id file(H5Fcreate(g_path.c_str(), H5F_ACC_TRUNC, fcpl.id, fapl.id), H5Fclose);
  if (!file.ok()) return false;
  Id root(H5Gopen2(file.id, "/", H5P_DEFAULT), H5Gclose);
  if (!root.ok()) return false;

  scl::io::RunSummary& s = expect->summary;
  Value v;
  bool& ok = expect->valid;
  ok = put_attr(in, root.id, "scl_version", Want::kString, &v) && ok;
  ok = put_attr(in, root.id, "seed", Want::kUnsigned, &v) && ok;
  s.seed = v.u;
  ok = put_attr(in, root.id, "config_name", Want::kString, &v) && ok;
  s.config_name = v.s;
  ok = put_attr(in, root.id, "complete", Want::kInteger, &v) && ok;
  s.complete = v.i != 0;

  const int groups = in.ConsumeIntegralInRange<int>(0, 4);
  // stage_count: usually the number of groups, sometimes any number (a negative one is an error,
  // a larger one means a missing group).
  const int count_how = in.ConsumeIntegralInRange<int>(0, 7);
  if (count_how == 0) {
    Id space(H5Screate(H5S_SCALAR), H5Sclose);
    Id attr(H5Acreate2(root.id, "stage_count", H5T_STD_I32LE, space.id, H5P_DEFAULT, H5P_DEFAULT),
            H5Aclose);
    ok = attr.ok() && H5Awrite(attr.id, H5T_NATIVE_INT, &groups) >= 0 && ok;
  } else {
    ok = put_attr(in, root.id, "stage_count", Want::kInteger, &v) && v.i == groups && ok;
  }
  put_junk(in, root.id);

  if (in.ConsumeIntegralInRange<int>(0, 7) == 7) {
    put_non_group(in, root.id, "stages");
    ok = false;
    return true;
  }
  Id stages(H5Gcreate2(root.id, "stages", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
  if (!stages.ok()) return false;
  for (int i = 0; i < groups; ++i) {
    const std::string name = std::to_string(i);
    if (in.ConsumeIntegralInRange<int>(0, 7) == 7) {
      put_non_group(in, stages.id, name.c_str());
      ok = false;
      continue;
    }
    Id g(H5Gcreate2(stages.id, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    if (!g.ok()) return false;
    scl::io::StageSummary st;
    ok = put_attr(in, g.id, "name", Want::kString, &v) && ok;
    st.name = v.s;
    ok = put_attr(in, g.id, "stabilising", Want::kInteger, &v) && ok;
    st.stabilising = v.i != 0;
    ok = put_attr(in, g.id, "gain_error", Want::kDouble, &v) && ok;
    st.gain_error = v.d;
    ok = put_attr(in, g.id, "fss_entries", Want::kInteger, &v) && ok;
    st.fss_entries = v.i;
    ok = put_attr(in, g.id, "interventions", Want::kInteger, &v) && ok;
    st.interventions = v.i;
    ok = put_attr(in, g.id, "tracking_rmse", Want::kDouble, &v) && ok;
    st.tracking_rmse = v.d;
    ok = put_attr(in, g.id, "wall_seconds", Want::kDouble, &v) && ok;
    st.wall_seconds = v.d;
    put_junk(in, g.id);
    s.stages.push_back(st);
  }
  return true;
}

bool same(double a, double b) {
  return (std::isnan(a) && std::isnan(b)) || std::memcmp(&a, &b, sizeof a) == 0;
}

void check_equal(const scl::io::RunSummary& want, const scl::io::RunSummary& got) {
  if (got.seed != want.seed) bug("seed read back differs");
  if (got.config_name != want.config_name) bug("config_name read back differs");
  if (got.complete != want.complete) bug("complete read back differs");
  if (got.stages.size() != want.stages.size()) bug("stage count read back differs");
  for (std::size_t i = 0; i < want.stages.size(); ++i) {
    const auto& a = want.stages[i];
    const auto& b = got.stages[i];
    if (a.name != b.name || a.stabilising != b.stabilising || !same(a.gain_error, b.gain_error) ||
        a.fss_entries != b.fss_entries || a.interventions != b.interventions ||
        !same(a.tracking_rmse, b.tracking_rmse) || !same(a.wall_seconds, b.wall_seconds))
      bug("stage " + std::to_string(i) + " read back differs");
  }
}

bool write_raw(const std::uint8_t* data, std::size_t size) {
  std::FILE* f = std::fopen(g_path.c_str(), "wb");
  if (f == nullptr) return false;
  const bool ok = std::fwrite(data, 1, size, f) == size;
  return std::fclose(f) == 0 && ok;
}

void remove_temp() { std::remove(g_path.c_str()); }

/// Open identifiers per HDF5 ID type (predefined types and property lists included).
std::vector<hsize_t> open_ids() {
  const H5I_type_t types[] = {H5I_FILE,      H5I_GROUP, H5I_DATATYPE,    H5I_DATASPACE,
                              H5I_DATASET,   H5I_ATTR,  H5I_GENPROP_LST, H5I_ERROR_STACK};
  std::vector<hsize_t> out;
  for (H5I_type_t t : types) {
    hsize_t n = 0;
    H5Inmembers(t, &n);
    out.push_back(n);
  }
  return out;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* /*argc*/, char*** /*argv*/) {
  // SCL_FUZZ_TMPDIR: a directory that scripts/fuzz removes afterwards (a crashing or timed-out
  // process cannot remove its file). Else tmpfs if there is one.
  const char* dir = std::getenv("SCL_FUZZ_TMPDIR");
  if (dir == nullptr) dir = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : std::getenv("TMPDIR");
  g_path = std::string(dir != nullptr ? dir : "/tmp") + "/scl-fuzz-hdf5-" +
           std::to_string(getpid()) + ".h5";
  std::atexit(remove_temp);
  const char* raw = std::getenv("SCL_FUZZ_HDF5_RAW");
  g_raw = raw == nullptr || std::strcmp(raw, "0") != 0;
  H5open();
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // the recipe builder fails on purpose at times
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const char kSignature[] = "\x89HDF\r\n\x1a\n";
  const bool raw = size >= 8 && std::memcmp(data, kSignature, 8) == 0;
  const std::vector<hsize_t> ids_before = open_ids();
  Expected expect;
  if (raw) {
    if (!g_raw) return -1;  // not added to the corpus
    if (!write_raw(data, size)) bug("cannot write " + g_path);
    expect.valid = false;
  } else {
    FuzzedDataProvider in(data, size);
    if (!build(in, &expect)) return 0;
  }
  try {
    const scl::io::RunSummary got = scl::io::read_summary(g_path);
    if (expect.valid) check_equal(expect.summary, got);
  } catch (const scl::RunError& e) {
    if (expect.valid) bug(std::string("a well-formed file is rejected: ") + e.what());
  }
  if (open_ids() != ids_before) bug("read_summary left HDF5 identifiers open");
  return 0;
}
