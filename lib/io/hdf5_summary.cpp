// read_summary: the root attributes and per-stage metrics of a result file (hdf5_writer.hpp).
#include <fmt/format.h>

#include <vector>

#include "common/error.hpp"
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

Handle open_group(hid_t parent, const std::string& name, const std::string& path) {
  const htri_t exists = H5Lexists(parent, name.c_str(), H5P_DEFAULT);
  if (exists < 0) detail::fail(path);
  if (exists == 0) throw Hdf5Error(path + " is missing");
  return checked(H5Gopen2(parent, name.c_str(), H5P_DEFAULT), H5Gclose, path + ": open group");
}

RunSummary read_file(const std::string& file_path) {
  Handle fapl = checked(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "create file access property list");
  check(H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG), "set file close degree");
  Handle file =
      checked(H5Fopen(file_path.c_str(), H5F_ACC_RDONLY, fapl.get()), H5Fclose, "open file");
  Handle root = checked(H5Gopen2(file.get(), "/", H5P_DEFAULT), H5Gclose, "open root group");

  RunSummary summary;
  read_string(root.get(), "/", "scl_version");  // identifies the file as an scl result
  summary.seed = read_unsigned(root.get(), "/", "seed");
  summary.config_name = read_string(root.get(), "/", "config_name");
  summary.complete = read_integer(root.get(), "/", "complete") != 0;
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
    s.fss_entries = read_integer(g.get(), where, "fss_entries");
    s.interventions = read_integer(g.get(), where, "interventions");
    if (H5Aexists(g.get(), "fss_entries_unfiltered") > 0)
      s.fss_entries_unfiltered = read_integer(g.get(), where, "fss_entries_unfiltered");
    if (H5Aexists(g.get(), "fss_entries_certified") > 0)
      s.fss_entries_certified = read_integer(g.get(), where, "fss_entries_certified");
    s.tracking_rmse = read_double(g.get(), where, "tracking_rmse");
    s.wall_seconds = read_double(g.get(), where, "wall_seconds");
    summary.stages.push_back(std::move(s));
  }
  return summary;
}

}  // namespace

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
