#include "io/hdf5_writer.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <initializer_list>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <system_error>
#include <vector>

#include "agent/q_learner.hpp"  // UpdateStatus, for kernel/status's legend (header only)
#include "common/error.hpp"
#include "common/sha256.hpp"
#include "io/atomic_file.hpp"
#include "io/hdf5_handle.hpp"

namespace scl::io {
namespace {

using detail::check;
using detail::checked;
using detail::Handle;
using experiment::RowMatrix;
using experiment::RunRecord;
using experiment::StageRecord;

static_assert(sizeof(int) == 4, "Eigen::VectorXi episodes are written as int32");

/// An open group together with its path, for error messages.
struct Group {
  Handle handle;
  std::string path;
  hid_t id() const { return handle.get(); }
  std::string child(const std::string& name) const {
    return path == "/" ? "/" + name : path + "/" + name;
  }
};

/// Creation state shared by every object of one file: property lists that switch object
/// timestamps off (so the bytes depend on the record only) and the variable-length UTF-8 string
/// type.
class Writer {
 public:
  Writer()
      : dcpl_(checked(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, "create dataset property list")),
        gcpl_(checked(H5Pcreate(H5P_GROUP_CREATE), H5Pclose, "create group property list")),
        string_(checked(H5Tcopy(H5T_C_S1), H5Tclose, "create string type")),
        scalar_(checked(H5Screate(H5S_SCALAR), H5Sclose, "create scalar dataspace")) {
    check(H5Pset_obj_track_times(dcpl_.get(), false), "disable dataset timestamps");
    check(H5Pset_layout(dcpl_.get(), H5D_CONTIGUOUS), "set contiguous layout");
    check(H5Pset_obj_track_times(gcpl_.get(), false), "disable group timestamps");
    check(H5Tset_size(string_.get(), H5T_VARIABLE), "create string type");
    check(H5Tset_cset(string_.get(), H5T_CSET_UTF8), "create string type");
  }

  Group group(const Group& parent, const std::string& name) const {
    const std::string path = parent.child(name);
    return Group{
        checked(H5Gcreate2(parent.id(), name.c_str(), H5P_DEFAULT, gcpl_.get(), H5P_DEFAULT),
                H5Gclose, path + ": create group"),
        path};
  }

  /// Writes a dataset of shape `dims` from contiguous row-major `data`; with a zero extent
  /// nothing is transferred and `data` may be null.
  void dataset(const Group& parent, const std::string& name, hid_t file_type, hid_t mem_type,
               std::initializer_list<hsize_t> dims, const void* data) const {
    const std::string path = parent.child(name);
    Handle space = checked(H5Screate_simple(static_cast<int>(dims.size()), dims.begin(), nullptr),
                           H5Sclose, path + ": create dataspace");
    Handle set = checked(H5Dcreate2(parent.id(), name.c_str(), file_type, space.get(), H5P_DEFAULT,
                                    untimed_default_ ? H5P_DATASET_CREATE_DEFAULT : dcpl_.get(),
                                    H5P_DEFAULT),
                         H5Dclose, path + ": create dataset");
    hsize_t count = 1;
    for (hsize_t d : dims) count *= d;
    digests_[path] = detail::dataset_digest(dims.begin(), dims.size(), data,
                                            count * H5Tget_size(mem_type));
    if (count > 0) {
      check(H5Dwrite(set.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data),
            path + ": write dataset");
    }
    // Kept open for the attributes that describe it (open_dataset): a reopen costs a path
    // lookup and a second close; finish_datasets() closes it before the file is finished.
    open_.insert_or_assign(path, std::move(set));
  }

  /// A dataset written before, to attach attributes to it: the one dataset() left open, else
  /// opened (a streamed series). The returned Group closes only what it opened.
  Group open_dataset(const Group& parent, const std::string& name) const {
    const std::string path = parent.child(name);
    if (const auto it = open_.find(path); it != open_.end())
      return Group{Handle(it->second.get(), nullptr), path};
    return Group{checked(H5Dopen2(parent.id(), name.c_str(), H5P_DEFAULT), H5Dclose,
                         path + ": open dataset"),
                 path};
  }

  /// Closes the datasets dataset() left open (before the file is flushed and closed).
  void finish_datasets() const {
    for (auto& [path, set] : open_) check(set.close(), path + ": close dataset");
    open_.clear();
  }

  /// The first `rows` rows of a row-major time series.
  void series(const Group& parent, const std::string& name, const RowMatrix& m,
              std::int64_t rows) const {
    dataset(parent, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
            {static_cast<hsize_t>(rows), static_cast<hsize_t>(m.cols())}, m.data());
  }

  /// A column-major Eigen matrix stored row-major, i.e. as written on paper.
  void matrix(const Group& parent, const std::string& name, const Eigen::MatrixXd& m) const {
    const RowMatrix row_major = m;
    dataset(parent, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
            {static_cast<hsize_t>(m.rows()), static_cast<hsize_t>(m.cols())}, row_major.data());
  }

  void scalar_attr(hid_t obj, const std::string& where, const char* name, hid_t file_type,
                   hid_t mem_type, const void* value) const {
    // The message is formatted only on a failure (213 attributes a file).
    // (No HDF5 call between a failure and fail(): a successful one clears the error stack.)
    const auto fail = [&] { detail::fail(fmt::format("{}: write attribute '{}'", where, name)); };
    Handle attr(H5Acreate2(obj, name, file_type, scalar_.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    if (attr.get() < 0) fail();
    if (H5Awrite(attr.get(), mem_type, value) < 0) fail();
    if (attr.close() < 0) fail();
  }

  /// data_sha256: the digest of every dataset written so far (detail::combine_digests).
  std::string data_digest() const { return detail::combine_digests(digests_); }
  /// The digest of a dataset written by other means (StreamedDataset).
  void set_digest(const std::string& path, std::string digest) const {
    digests_[path] = std::move(digest);
  }

  void attr(const Group& g, const char* name, int value) const {
    scalar_attr(g.id(), g.path, name, H5T_STD_I32LE, H5T_NATIVE_INT, &value);
  }
  void attr(const Group& g, const char* name, bool value) const { attr(g, name, value ? 1 : 0); }
  void attr(const Group& g, const char* name, std::int64_t value) const {
    scalar_attr(g.id(), g.path, name, H5T_STD_I64LE, H5T_NATIVE_INT64, &value);
  }
  void attr(const Group& g, const char* name, std::uint64_t value) const {
    scalar_attr(g.id(), g.path, name, H5T_STD_U64LE, H5T_NATIVE_UINT64, &value);
  }
  void attr(const Group& g, const char* name, double value) const {
    scalar_attr(g.id(), g.path, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &value);
  }
  void attr(const Group& g, const char* name, const std::string& value) const {
    const char* text = value.c_str();
    scalar_attr(g.id(), g.path, name, string_.get(), string_.get(), &text);
  }

  /// A one-dimensional array of variable-length strings; an empty list has extent 0.
  void attr(const Group& g, const char* name, const std::vector<std::string>& values) const {
    const auto fail = [&] { detail::fail(fmt::format("{}: write attribute '{}'", g.path, name)); };
    const hsize_t size = values.size();
    const Handle space(H5Screate_simple(1, &size, nullptr), H5Sclose);
    if (space.get() < 0) fail();
    Handle attr(H5Acreate2(g.id(), name, string_.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
                H5Aclose);
    if (attr.get() < 0) fail();
    if (size > 0) {
      std::vector<const char*> texts;
      texts.reserve(values.size());
      for (const std::string& v : values) texts.push_back(v.c_str());
      if (H5Awrite(attr.get(), string_.get(), texts.data()) < 0) fail();
    }
    if (attr.close() < 0) fail();
  }

 private:
  friend class UntimedDefaultDcpl;
  Handle dcpl_;
  /// dataset() creates with libhdf5's default creation property list, which libhdf5 takes by
  /// reference where it copies any other (~4 % of write_hdf5): set by an UntimedDefaultDcpl, while
  /// the default has timestamps off like dcpl_.
  mutable bool untimed_default_{false};
  Handle gcpl_;
  Handle string_;
  Handle scalar_;  ///< the dataspace of every scalar attribute
  mutable std::map<std::string, Handle> open_;  ///< dataset path -> the dataset, still open
  mutable std::map<std::string, std::string> digests_;  ///< dataset path -> its digest
};

/// While it lives, `w`'s datasets are created with libhdf5's default dataset creation property
/// list, whose object timestamps it switches off (and back on after). Only within one hold of
/// lib/io's mutex: every HDF5 call of the process is then ours. The default list's other
/// properties are those of Writer::dcpl_ (contiguous layout, checked), so the datasets and their
/// properties are the same; only where libhdf5 places objects in the file differs.
class UntimedDefaultDcpl {
 public:
  explicit UntimedDefaultDcpl(const Writer& w) : w_(w) {
    check(H5Pget_obj_track_times(H5P_DATASET_CREATE_DEFAULT, &old_),
          "read default dataset timestamps");
    if (H5Pget_layout(H5P_DATASET_CREATE_DEFAULT) != H5D_CONTIGUOUS)
      detail::fail("default dataset layout is not contiguous");
    check(H5Pset_obj_track_times(H5P_DATASET_CREATE_DEFAULT, false),
          "disable default dataset timestamps");
    w_.untimed_default_ = true;
  }
  ~UntimedDefaultDcpl() {
    w_.untimed_default_ = false;
    H5Pset_obj_track_times(H5P_DATASET_CREATE_DEFAULT, old_);
  }
  UntimedDefaultDcpl(const UntimedDefaultDcpl&) = delete;
  UntimedDefaultDcpl& operator=(const UntimedDefaultDcpl&) = delete;

 private:
  const Writer& w_;
  hbool_t old_{true};
};

/// strerror text, thread-safe (the sweep writes from several threads).
std::string error_text(int err) { return std::generic_category().message(err); }

// ---------------------------------------------------------------------------------------------
// Record consistency, checked before a file is created so that a bad record never leaves one.

void require(bool ok, const std::string& path, const std::string& rule) {
  if (!ok) throw RunError(fmt::format("{}: inconsistent record: {}", path, rule));
}

void validate_stage(const StageRecord& s, std::size_t i, const std::string& path) {
  const std::string at = fmt::format("stages[{}]", i);
  require(s.steps >= 0, path, fmt::format("{}.steps is {}, expected >= 0", at, s.steps));
  require(!s.streamed, path,
          fmt::format("{} was streamed to a ResultStream; its series are not in the record", at));
  require(s.record.level != experiment::RecordLevel::kDecimated || s.record.every >= 1, path,
          fmt::format("{}.record.every is {}, expected >= 1", at, s.record.every));
  const std::int64_t rows = s.record.rows(s.steps);
  const std::string want =
      s.record.level == experiment::RecordLevel::kFull
          ? fmt::format("steps = {}", s.steps)
          : fmt::format("the {} rows that record level {} (every {}) keeps of steps = {}", rows,
                        experiment::to_string(s.record.level), s.record.every, s.steps);
  const auto vector_ok = [&](const char* name, Eigen::Index size) {
    require(size >= rows, path,
            fmt::format("{}.{} has {} entries, expected at least {}", at, name, size, want));
  };
  vector_ok("t", s.t.size());
  vector_ok("episode", s.episode.size());
  vector_ok("cost", s.cost.size());
  if (!s.safety_mode.empty())
    vector_ok("safety_mode", static_cast<Eigen::Index>(s.safety_mode.size()));
  // A series without columns (p = 0, say) may be left unallocated.
  const auto series_ok = [&](const char* name, const RowMatrix& m) {
    require(m.cols() == 0 || m.rows() >= rows, path,
            fmt::format("{}.{} has {} rows, expected at least {}", at, name, m.rows(), want));
  };
  series_ok("x", s.x);
  series_ok("x_meas", s.x_meas);
  series_ok("r", s.r);
  series_ok("u", s.u);
  series_ok("u_agent", s.u_agent);
  require(s.history.status.size() == s.history.t.size() &&
              s.history.gain_error.size() == s.history.t.size(),
          path, fmt::format("{}.history has columns of {}, {} and {} entries, expected equal", at,
                            s.history.t.size(), s.history.status.size(), s.history.gain_error.size()));
  for (std::size_t k = 1; k < s.updates.size(); ++k) {
    const auto& first = s.updates.front();
    const auto& u = s.updates[k];
    require(u.H.rows() == first.H.rows() && u.H.cols() == first.H.cols(), path,
            fmt::format("{}.updates[{}].H is {}x{}, expected {}x{} as updates[0]", at, k,
                        u.H.rows(), u.H.cols(), first.H.rows(), first.H.cols()));
    require(u.K.rows() == first.K.rows() && u.K.cols() == first.K.cols(), path,
            fmt::format("{}.updates[{}].K is {}x{}, expected {}x{} as updates[0]", at, k,
                        u.K.rows(), u.K.cols(), first.K.rows(), first.K.cols()));
  }
}

// ---------------------------------------------------------------------------------------------
// Self-description: column names and units on the datasets, the status legend, the cost.

/// Legend of kernel/status, indexed by the stored value. A switch without default, so a new
/// agent::UpdateStatus enumerator is a -Wswitch warning here until it is named.
constexpr const char* status_name(agent::UpdateStatus s) {
  switch (s) {
    case agent::UpdateStatus::kCollecting: return "collecting";
    case agent::UpdateStatus::kAccepted: return "accepted";
    case agent::UpdateStatus::kRankDeficient: return "rank_deficient";
    case agent::UpdateStatus::kIllConditioned: return "ill_conditioned";
    case agent::UpdateStatus::kNonFinite: return "non_finite";
    case agent::UpdateStatus::kSingularHuu: return "singular_H_uu";
    case agent::UpdateStatus::kIndefiniteHuu: return "indefinite_H_uu";
    case agent::UpdateStatus::kNoRiccatiSolution: return "no_riccati_solution";
  }
  return "unknown";
}

std::vector<std::string> status_legend() {
  std::vector<std::string> legend;
  for (int i = 0; i <= static_cast<int>(agent::UpdateStatus::kNoRiccatiSolution); ++i)
    legend.emplace_back(status_name(static_cast<agent::UpdateStatus>(i)));
  return legend;
}

bool ends_with(const std::string& s, const std::string& tail) {
  return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

/// SI unit of a plant state from the plants' naming (plant/mass_spring_damper.cpp: <mass>.x [m],
/// <mass>.v [m/s]; plant/quadrotor.cpp: phi theta psi [rad], p q r [rad/s], x y z [m],
/// u v w [m/s]); "" where the name does not tell (generic LTI plants).
std::string state_unit(const std::string& name, bool quadrotor) {
  if (quadrotor) {
    if (name == "phi" || name == "theta" || name == "psi") return "rad";
    if (name == "p" || name == "q" || name == "r") return "rad/s";
    if (name == "x" || name == "y" || name == "z") return "m";
    if (name == "u" || name == "v" || name == "w") return "m/s";
  }
  if (ends_with(name, ".x")) return "m";
  if (ends_with(name, ".v")) return "m/s";
  return "";
}

/// Plant inputs: MSD forces <mass>.f [N]; quadrotor f_t [N], tau_* [N·m], Omega* [rad/s].
std::string input_unit(const std::string& name) {
  if (name.rfind("Omega", 0) == 0) return "rad/s";
  if (name == "f_t" || ends_with(name, ".f") || name.rfind("f_", 0) == 0) return "N";
  if (name.rfind("tau", 0) == 0) return "N·m";
  return "";
}

std::vector<std::string> state_units(const StageRecord& s) {
  bool quadrotor = false;
  for (const auto& n : s.state_names) quadrotor = quadrotor || n == "phi" || n == "theta";
  std::vector<std::string> units;
  for (const auto& n : s.state_names) units.push_back(state_unit(n, quadrotor));
  return units;
}

/// A reference has the unit of the state tracking it (tracking_names "state-reference"), and
/// "<ref>.rate" that unit per second.
std::vector<std::string> reference_units(const StageRecord& s) {
  const std::vector<std::string> x_units = state_units(s);
  const auto tracked_unit = [&](const std::string& ref) -> std::string {
    for (std::size_t i = 0; i < s.state_names.size(); ++i)
      for (const auto& t : s.tracking_names)
        if (t == s.state_names[i] + "-" + ref) return x_units[i];
    return "";
  };
  std::vector<std::string> units;
  for (const auto& r : s.reference_names) {
    std::string u = tracked_unit(r);
    if (u.empty() && ends_with(r, ".rate")) {
      u = tracked_unit(r.substr(0, r.size() - 5));
      if (!u.empty()) u += "/s";
    }
    units.push_back(u);
  }
  return units;
}

std::vector<std::string> input_units(const std::vector<std::string>& names) {
  std::vector<std::string> units;
  for (const auto& n : names) units.push_back(input_unit(n));
  return units;
}

/// `columns` and `units` (one per column) on the time series `name`.
void describe_series(const Writer& w, const Group& parent, const std::string& name,
                     const std::vector<std::string>& columns,
                     const std::vector<std::string>& units) {
  const Group d = w.open_dataset(parent, name);
  w.attr(d, "columns", columns);
  w.attr(d, "units", units);
}

constexpr const char* kCostDefinition =
    "y'Q1 y + u_a'R u_a per step, y = [x_meas; r] (measured state, not the true one, and the "
    "reference), Q1 = C1'Q C1 on the tracking errors e = C1 y, u_a = the agent's rows of the "
    "applied input u (after saturation and the safety filter, excitation included)";

// ---------------------------------------------------------------------------------------------

/// The summary level's history: kernel/{t,status,gain_error}, written from the record's columns.
void write_update_history(const Writer& w, const Group& stage, const StageRecord& s) {
  const Group g = w.group(stage, "kernel");
  const auto& h = s.history;
  const auto U = static_cast<hsize_t>(h.t.size());
  w.dataset(g, "t", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {U}, h.t.data());
  w.dataset(g, "status", H5T_STD_I32LE, H5T_NATIVE_INT32, {U}, h.status.data());
  w.dataset(g, "gain_error", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {U}, h.gain_error.data());
  w.attr(w.open_dataset(g, "t"), "units", std::string("s"));
  const Group d = w.open_dataset(g, "status");
  w.attr(d, "legend", status_legend());
  w.attr(d, "description",
         std::string("agent::UpdateStatus, legend[status]: 1 accepted (kernel updated); "
                     "any other value rejected, kernel kept"));
}

/// The shapes of kernel/H (U x h_rows x h_cols) and kernel/K (U x k_rows x k_cols): the first
/// update's, or without updates what a kernel of this stage is, d x d and m_a x (n+p).
struct KernelShape {
  Eigen::Index h_rows, h_cols, k_rows, k_cols;
};
KernelShape kernel_shape(const StageRecord& s, const experiment::KernelUpdate* first) {
  if (first != nullptr) return {first->H.rows(), first->H.cols(), first->K.rows(), first->K.cols()};
  const Eigen::Index h = s.initial_H.rows() > 0 ? s.initial_H.rows()
                                                : static_cast<Eigen::Index>(s.kernel_names.size());
  return {h, h, s.u_agent.cols(), s.x.cols() + s.r.cols()};
}

void describe_kernel(const Writer& w, const Group& g, const StageRecord& s);

void write_kernel_updates(const Writer& w, const Group& stage, const StageRecord& s) {
  if (!s.record.per_update_matrices()) return write_update_history(w, stage, s);
  const Group g = w.group(stage, "kernel");
  const std::size_t count = s.updates.size();
  const auto U = static_cast<hsize_t>(count);
  // Without updates the shapes still say what a kernel of this stage is: d x d and
  // m_a x (n+p).
  Eigen::Index h_rows = s.initial_H.rows() > 0 ? s.initial_H.rows()
                                               : static_cast<Eigen::Index>(s.kernel_names.size());
  Eigen::Index h_cols = h_rows;
  Eigen::Index k_rows = s.u_agent.cols();
  Eigen::Index k_cols = s.x.cols() + s.r.cols();
  if (count > 0) {
    h_rows = s.updates.front().H.rows();
    h_cols = s.updates.front().H.cols();
    k_rows = s.updates.front().K.rows();
    k_cols = s.updates.front().K.cols();
  }

  std::vector<double> t(count), condition(count), gain_error(count), radius(count);
  std::vector<std::int32_t> status(count), rank(count);
  const std::size_t kept = s.record.per_update_matrices() ? count : 0;
  std::vector<double> H(kept * h_rows * h_cols), K(kept * k_rows * k_cols);
  for (std::size_t k = 0; k < count; ++k) {
    const auto& u = s.updates[k];
    t[k] = u.t;
    status[k] = u.status;
    rank[k] = u.rank;
    condition[k] = u.condition;
    gain_error[k] = u.gain_error;
    radius[k] = u.closed_loop_radius;
    if (k >= kept) continue;
    Eigen::Map<RowMatrix>(H.data() + k * h_rows * h_cols, h_rows, h_cols) = u.H;
    Eigen::Map<RowMatrix>(K.data() + k * k_rows * k_cols, k_rows, k_cols) = u.K;
  }
  const bool matrices = s.record.per_update_matrices();
  w.dataset(g, "t", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {U}, t.data());
  if (matrices) {
    w.dataset(g, "H", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
              {U, static_cast<hsize_t>(h_rows), static_cast<hsize_t>(h_cols)}, H.data());
    w.dataset(g, "K", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
              {U, static_cast<hsize_t>(k_rows), static_cast<hsize_t>(k_cols)}, K.data());
  }
  w.dataset(g, "status", H5T_STD_I32LE, H5T_NATIVE_INT32, {U}, status.data());
  w.dataset(g, "condition", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {U}, condition.data());
  w.dataset(g, "rank", H5T_STD_I32LE, H5T_NATIVE_INT32, {U}, rank.data());
  w.dataset(g, "gain_error", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {U}, gain_error.data());
  w.dataset(g, "closed_loop_radius", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {U}, radius.data());
  describe_kernel(w, g, s);
}

/// The attributes of kernel/{t,H,K,status} (per_update_matrices levels).
void describe_kernel(const Writer& w, const Group& g, const StageRecord& s) {
  const bool matrices = s.record.per_update_matrices();
  w.attr(w.open_dataset(g, "t"), "units", std::string("s"));
  if (matrices) {
    const Group d = w.open_dataset(g, "H");
    w.attr(d, "rows", s.kernel_names);
    w.attr(d, "columns", s.kernel_names);
    w.attr(d, "description",
           std::string("kernel H after each attempt, Q(Z) = Z'H Z, Z = [x; r; u_a]"));
  }
  if (matrices) {
    const Group d = w.open_dataset(g, "K");
    std::vector<std::string> columns = s.state_names;
    columns.insert(columns.end(), s.reference_names.begin(), s.reference_names.end());
    w.attr(d, "rows", s.agent_input_names);
    w.attr(d, "columns", columns);
    w.attr(d, "description", std::string("agent gain after each attempt, u_a = -K [x; r]"));
  }
  {
    const Group d = w.open_dataset(g, "status");
    w.attr(d, "legend", status_legend());
    w.attr(d, "description",
           std::string("agent::UpdateStatus, legend[status]: 1 accepted (kernel updated); "
                       "any other value rejected, kernel kept"));
  }
}

void write_safety_series(const Writer& w, const Group& safety, const StageRecord& s,
                         std::int64_t rows);

/// The groups of a stage whose series were streamed (ResultStream), created before its end.
struct StreamedGroups {
  const Group* kernel;  ///< nullptr at the summary level (write_update_history creates it)
  const Group* safety;
  const Group* sysid;
};

/// Everything of stage group `g` but, when `streamed` is set, the streamed datasets (finished by
/// ResultStream before): attributes, descriptions, matrices, groups.
void write_stage_body(const Writer& w, const Group& g, const StageRecord& s,
                      const StreamedGroups* streamed) {
  w.attr(g, "name", s.name);
  w.attr(g, "state_names", s.state_names);
  w.attr(g, "input_names", s.input_names);
  w.attr(g, "reference_names", s.reference_names);
  w.attr(g, "agent_input_names", s.agent_input_names);
  w.attr(g, "kernel_names", s.kernel_names);
  w.attr(g, "tracking_names", s.tracking_names);
  w.attr(g, "supervisor_input_names", s.supervisor_input_names);
  w.attr(g, "dt", s.dt);
  w.attr(g, "seed", s.seed);
  w.attr(g, "steps", s.steps);
  w.attr(g, "record_level", std::string(experiment::to_string(s.record.level)));
  w.attr(g, "record_every", s.record.every);

  const experiment::StageMetrics& m = s.metrics;
  w.attr(g, "stabilising", m.stabilising);
  w.attr(g, "gain_error", m.gain_error);
  w.attr(g, "cost_suboptimality", m.cost_suboptimality);
  w.attr(g, "fss_entries", m.fss_entries);
  w.attr(g, "interventions", m.interventions);
  w.attr(g, "fss_entries_unfiltered", m.fss_entries_unfiltered);
  w.attr(g, "fss_entries_certified", m.fss_entries_certified);
  w.attr(g, "first_model_time", m.first_model_time);
  w.attr(g, "hold_release_time", m.hold_release_time);
  w.attr(g, "held_steps", m.held_steps);
  w.attr(g, "prior_conflicts", m.prior_conflicts);
  w.attr(g, "sysid_coverage", m.sysid_coverage);
  w.attr(g, "tracking_rmse", m.tracking_rmse);
  w.attr(g, "wall_seconds", m.wall_seconds);
  w.attr(g, "closed_loop_radius", m.closed_loop_radius);
  w.attr(g, "updates_accepted", m.updates_accepted);
  w.attr(g, "updates_rejected", m.updates_rejected);
  w.attr(g, "rejected_rank_deficient", m.rejected_rank_deficient);
  w.attr(g, "rejected_ill_conditioned", m.rejected_ill_conditioned);
  w.attr(g, "rejected_non_finite", m.rejected_non_finite);
  w.attr(g, "rejected_singular_H_uu", m.rejected_singular_huu);
  w.attr(g, "rejected_indefinite_H_uu", m.rejected_indefinite_huu);
  w.attr(g, "rejected_no_riccati", m.rejected_no_riccati);
  w.attr(g, "filter_approve", m.filter_approve);
  w.attr(g, "filter_suggest", m.filter_suggest);
  w.attr(g, "filter_backup", m.filter_backup);
  w.attr(g, "filter_last_resort", m.filter_last_resort);
  w.attr(g, "optimum_ok", m.optimum_ok);
  w.attr(g, "diverged", m.diverged);
  w.attr(g, "note", m.note);

  // The per-step series: every step (full), every `every`-th (decimated) or none (summary).
  const bool series = s.record.level != experiment::RecordLevel::kSummary;
  const std::int64_t rows = s.record.rows(s.steps);
  const auto N = static_cast<hsize_t>(rows);
  if (series && streamed == nullptr) {
    w.dataset(g, "t", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {N}, s.t.data());
    w.dataset(g, "episode", H5T_STD_I32LE, H5T_NATIVE_INT, {N}, s.episode.data());
    w.series(g, "x", s.x, rows);
    w.series(g, "x_meas", s.x_meas, rows);
    w.series(g, "r", s.r, rows);
    w.series(g, "u", s.u, rows);
    w.series(g, "u_agent", s.u_agent, rows);
    w.dataset(g, "cost", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {N}, s.cost.data());
  }
  if (series) {
    w.attr(w.open_dataset(g, "t"), "units", std::string("s"));
    describe_series(w, g, "x", s.state_names, state_units(s));
    describe_series(w, g, "x_meas", s.state_names, state_units(s));
    describe_series(w, g, "r", s.reference_names, reference_units(s));
    describe_series(w, g, "u", s.input_names, input_units(s.input_names));
    describe_series(w, g, "u_agent", s.input_names, input_units(s.input_names));
    w.attr(w.open_dataset(g, "cost"), "definition", std::string(kCostDefinition));
  }

  if (streamed != nullptr && streamed->kernel != nullptr)
    describe_kernel(w, *streamed->kernel, s);
  else
    write_kernel_updates(w, g, s);
  w.matrix(g, "initial_H", s.initial_H);
  {
    const Group transfer = w.group(g, "transfer");
    w.attr(transfer, "note", s.transfer_note);
    w.dataset(transfer, "source_index", H5T_STD_I32LE, H5T_NATIVE_INT32,
              {static_cast<hsize_t>(s.transfer_source.size())}, s.transfer_source.data());
  }
  w.matrix(g, "final_H", s.final_H);
  w.matrix(g, "final_K", s.final_K);
  {
    const Group optimum = w.group(g, "optimum");
    w.matrix(optimum, "K", s.optimum_K);
    w.matrix(optimum, "H", s.optimum_H);
  }
  {
    const Group supervisor = w.group(g, "supervisor");
    if (s.supervisor_K.rows() == 0) {
      // No supervisor: keep the column count n+p so readers can still stack the matrix.
      const auto cols = static_cast<hsize_t>(s.x.cols() + s.r.cols());
      w.dataset(supervisor, "K", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {0, cols}, nullptr);
    } else {
      w.matrix(supervisor, "K", s.supervisor_K);
    }
  }
  {
    const Group metrics = w.group(g, "metrics");
    const auto& rmse = m.tracking_rmse_per_signal;
    w.dataset(metrics, "tracking_rmse", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
              {static_cast<hsize_t>(rmse.size())}, rmse.data());
  }
  {
    const Group own_safety = streamed != nullptr ? Group{} : w.group(g, "safety");
    const Group& safety = streamed != nullptr ? *streamed->safety : own_safety;
    w.attr(safety, "restricted_names", s.restricted_names);
    w.attr(safety, "backup_source_names",
           std::vector<std::string>{"none", "agent_gain", "stored", "perturbed", "random", "model_gain", "held_policy"});
    if (series && streamed == nullptr) write_safety_series(w, safety, s, rows);
  }
  {
    const Group own_sysid = streamed != nullptr ? Group{} : w.group(g, "sysid");
    const Group& sysid = streamed != nullptr ? *streamed->sysid : own_sysid;
    const auto S = static_cast<hsize_t>(s.sysid_rows);
    const auto P = static_cast<hsize_t>(s.sysid_names.size());
    w.attr(sysid, "parameter_names", s.sysid_names);
    if (series && streamed == nullptr) {
      w.dataset(sysid, "t", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {S}, s.sysid_t.data());
      w.dataset(sysid, "estimate", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {S, P}, s.sysid_estimate.data());
      w.dataset(sysid, "bound", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {S, P}, s.sysid_bound.data());
      w.dataset(sysid, "coverage", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {S}, s.sysid_coverage.data());
    }
    if (s.record.level != experiment::RecordLevel::kFull && s.final_model.valid) {
      // The identifier's last model, in the layout of estimate/bound's rows (full files have
      // the layout of scl before record levels, without these).
      std::vector<double> estimate, bound;
      const sysid::UncertainModel& fm = s.final_model;
      for (const Eigen::MatrixXd* M : {&fm.A, &fm.B, &fm.F})
        for (Eigen::Index i = 0; i < M->rows(); ++i)
          for (Eigen::Index j = 0; j < M->cols(); ++j) estimate.push_back((*M)(i, j));
      for (const Eigen::MatrixXd* M : {&fm.dA, &fm.dB, &fm.dF})
        for (Eigen::Index i = 0; i < M->rows(); ++i)
          for (Eigen::Index j = 0; j < M->cols(); ++j) bound.push_back((*M)(i, j));
      w.dataset(sysid, "final_estimate", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
                {static_cast<hsize_t>(estimate.size())}, estimate.data());
      w.dataset(sysid, "final_bound", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
                {static_cast<hsize_t>(bound.size())}, bound.data());
    }
  }
}

void write_safety_series(const Writer& w, const Group& safety, const StageRecord& s,
                         std::int64_t rows) {
  const auto N = static_cast<hsize_t>(rows);
  {
    const std::vector<std::int8_t> inactive(s.safety_mode.empty() ? N : 0, std::int8_t{-1});
    const std::int8_t* mode = s.safety_mode.empty() ? inactive.data() : s.safety_mode.data();
    w.dataset(safety, "mode", H5T_STD_I8LE, H5T_NATIVE_INT8, {N}, mode);
    const auto r = static_cast<hsize_t>(s.restricted_names.size());
    const bool have = s.sss_lower.rows() >= rows && s.sss_lower.cols() == static_cast<Eigen::Index>(r);
    w.dataset(safety, "sss_lower", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {N, have ? r : 0}, have ? s.sss_lower.data() : nullptr);
    w.dataset(safety, "sss_upper", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {N, have ? r : 0}, have ? s.sss_upper.data() : nullptr);
    const bool steps_ok = s.backup_steps_left.size() >= static_cast<std::size_t>(rows);
    const std::vector<std::int32_t> none(steps_ok ? 0 : N, 0);
    w.dataset(safety, "backup_steps_left", H5T_STD_I32LE, H5T_NATIVE_INT32, {N}, steps_ok ? s.backup_steps_left.data() : none.data());
    w.dataset(safety, "candidates_tried", H5T_STD_I32LE, H5T_NATIVE_INT32, {N}, steps_ok ? s.candidates_tried.data() : none.data());
    w.dataset(safety, "backup_index", H5T_STD_I32LE, H5T_NATIVE_INT32, {N}, steps_ok ? s.backup_index.data() : none.data());
    const bool source_ok = s.backup_source.size() >= static_cast<std::size_t>(rows);
    const std::vector<std::int8_t> no_source(source_ok ? 0 : N, std::int8_t{0});
    w.dataset(safety, "backup_source", H5T_STD_I8LE, H5T_NATIVE_INT8, {N},
              source_ok ? s.backup_source.data() : no_source.data());
  }
}

// The file is built in memory (the core driver without a backing store) and written out by
// write_file_atomically: libhdf5 itself never does file I/O here. A full disk, an exceeded file
// size limit or a vanished directory is then an error of ours (open, write, close or rename with
// its errno), never a failed H5Dclose/H5Fclose. libhdf5 1.10 cannot recover from those: the
// half-destroyed file stays in its ID table and H5_term_library crashes at exit (HDFFV-11052,
// fixed in 1.14), so a full disk used to end in a segmentation fault after the error message.

/// Bytes of the datasets of `run`, to size the in-memory image in one step.
std::size_t data_bytes(const RunRecord& run) {
  std::size_t bytes = 0;
  for (const StageRecord& s : run.stages) {
    const auto rows = static_cast<std::size_t>(std::max<std::int64_t>(s.record.rows(s.steps), 0));
    const auto cols = static_cast<std::size_t>(s.x.cols() + s.x_meas.cols() + s.r.cols() +
                                               s.u.cols() + s.u_agent.cols() +
                                               s.sss_lower.cols() + s.sss_upper.cols());
    bytes += rows * (8 * (cols + 2) + 4 * 4 + 1);
    for (const auto& u : s.updates) bytes += 8 * static_cast<std::size_t>(u.H.size() + u.K.size() + 8);
    bytes += 20 * s.history.t.size();
    bytes += 8 * static_cast<std::size_t>(s.sysid_rows) *
             (2 * static_cast<std::size_t>(s.sysid_estimate.cols()) + 2);
  }
  return bytes;
}

/// The memory of a file in memory: the core driver allocates and grows it through file image
/// callbacks, so the finished file is written from it. (H5Fget_file_image copied all of it into
/// a zeroed buffer first: ~8 % of write_hdf5's time for a 2.4 MB file.)
class FileImage {
 public:
  FileImage() = default;
  FileImage(const FileImage&) = delete;
  FileImage& operator=(const FileImage&) = delete;
  ~FileImage() { std::free(mem_); }

  /// The file's bytes (after take_image).
  const void* data() const { return mem_; }
  std::size_t size() const { return size_; }

  /// Callbacks for H5Pset_file_image_callbacks; this object must outlive the file.
  H5FD_file_image_callbacks_t callbacks() {
    H5FD_file_image_callbacks_t c{};
    c.image_malloc = [](std::size_t size, H5FD_file_image_op_t, void* udata) -> void* {
      return static_cast<FileImage*>(udata)->resize(nullptr, size);
    };
    c.image_memcpy = [](void* dest, const void* src, std::size_t size, H5FD_file_image_op_t,
                        void*) -> void* { return std::memcpy(dest, src, size); };
    c.image_realloc = [](void* ptr, std::size_t size, H5FD_file_image_op_t, void* udata) -> void* {
      return static_cast<FileImage*>(udata)->resize(ptr, size);
    };
    c.image_free = [](void* ptr, H5FD_file_image_op_t, void* udata) -> herr_t {
      if (ptr != static_cast<FileImage*>(udata)->mem_) std::free(ptr);  // ours is kept: the file
      return 0;
    };
    c.udata_copy = [](void* udata) { return udata; };  // property list copies share this object
    c.udata_free = [](void*) -> herr_t { return 0; };
    c.udata = this;
    return c;
  }

  /// The memory the first allocation takes (at least), an estimate of the file's size: the core
  /// driver then grows the file in small steps within it, zeroing only what the file reaches
  /// (its pages are touched as the file grows into them), not a whole increment beyond it.
  void reserve(std::size_t bytes) { reserve_ = bytes; }

  /// After the file's last write: its bytes are the first `size` of the memory.
  void set_size(std::size_t size) {
    if (size > capacity_) detail::fail("file image larger than its memory");
    size_ = size;
  }

 private:
  void* resize(void* ptr, std::size_t size) {
    if (ptr != nullptr && ptr != mem_) return std::realloc(ptr, size);  // not the file's memory
    if (size <= capacity_) return mem_;
    // Beyond the reservation the memory grows by half again, so the small steps stay cheap.
    const std::size_t capacity = std::max({size, reserve_, capacity_ + capacity_ / 2});
    void* p = std::realloc(mem_, capacity);
    if (p == nullptr) return nullptr;  // mem_ unchanged, libhdf5 reports the failure
    mem_ = p;
    capacity_ = capacity;
    return p;
  }

  void* mem_{nullptr};
  std::size_t reserve_{0};
  std::size_t capacity_{0};
  std::size_t size_{0};
};

/// Raises libhdf5's free-list limits once, so that what one file's creation allocates is reused
/// by the next instead of going back to malloc: above all the metadata cache (H5C_t, ~0.5 MB,
/// calloc'ed per open file), which the default limit of 64 KB per list hands back to malloc at
/// every close, so each file faulted in and zeroed fresh pages (~7 % of write_hdf5).
void keep_free_lists() {
  static const bool done = [] {
    constexpr int kMiB = 1 << 20;
    // Regular (fixed-size) blocks: 1 MB per list, 8 MB in all; arrays and blocks: the defaults.
    check(H5set_free_list_limits(8 * kMiB, kMiB, 4 * kMiB, kMiB / 4, 16 * kMiB, kMiB),
          "set free list limits");
    return true;
  }();
  (void)done;
}

/// Creates the file in memory, in `image`, which reserves `estimate` bytes for it.
Handle create_file(const std::string& name, std::size_t estimate, FileImage& image) {
  keep_free_lists();
  Handle fcpl = checked(H5Pcreate(H5P_FILE_CREATE), H5Pclose, "create file creation property list");
  check(H5Pset_obj_track_times(fcpl.get(), false), "disable root group timestamps");
  Handle fapl = checked(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "create file access property list");
  check(H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG), "set file close degree");
  // The driver's growth step, which it zeroes at once: small, within the reserved memory.
  image.reserve(estimate);
  constexpr std::size_t kIncrement = std::size_t{64} << 10;
  check(H5Pset_fapl_core(fapl.get(), kIncrement, /*backing_store=*/false), "set in-memory file driver");
  // No sieve buffer: in memory it only adds a copy of every small dataset's bytes (and its
  // flush) to the one into the image (-4.5 % of libhdf5's instructions of a write; same bytes).
  check(H5Pset_sieve_buf_size(fapl.get(), 0), "disable sieve buffer");
  H5FD_file_image_callbacks_t callbacks = image.callbacks();
  check(H5Pset_file_image_callbacks(fapl.get(), &callbacks), "set file image callbacks");
  return checked(H5Fcreate(name.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()), H5Fclose,
                 "create file");
}

/// Finishes the file in `image` and closes it. Without the explicit flush libhdf5 1.10.8 leaves
/// a superblock that still has the end-of-file address of before the last objects (not
/// readable); after it, the memory holds the file a close would leave, and its size is the one
/// H5Fget_file_image reports. (H5Fget_file_image would also clear the superblock's status flags,
/// which superblocks of version 0, those of the default format bounds written here, do not have.)
void take_image(Handle& file, FileImage& image) {
  check(H5Fflush(file.get(), H5F_SCOPE_GLOBAL), "flush file");
  const ssize_t size = H5Fget_file_image(file.get(), nullptr, 0);
  if (size < 0) detail::fail("get file image size");
  check(file.close(), "close file");
  image.set_size(static_cast<std::size_t>(size));
}

void write_stage(const Writer& w, const Group& stages, std::size_t i, const StageRecord& s) {
  write_stage_body(w, w.group(stages, std::to_string(i)), s, nullptr);
}

/// The root attributes but the digests.
void write_root_attributes(const Writer& w, const Group& root, const RunRecord& run) {
  w.attr(root, "scl_version", run.scl_version);
  w.attr(root, "seed", run.seed);
  w.attr(root, "config", run.config_yaml);
  w.attr(root, "config_name", run.config_name);
  w.attr(root, "complete", run.complete);
  w.attr(root, "stage_count", static_cast<int>(run.stages.size()));
  // The stages' record level when they share one, else "mixed" (each stage says its own).
  std::string level = run.stages.empty() ? "full" : experiment::to_string(run.stages[0].record.level);
  for (const StageRecord& st : run.stages)
    if (st.record != run.stages[0].record) level = "mixed";
  w.attr(root, "record_level", level);
}

/// Provenance and integrity (read_summary, verify_result): what made the run, and a digest of
/// every dataset's shape and bytes. Written last.
void write_digests(const Writer& w, const Group& root, const RunRecord& run) {
  w.attr(root, "config_sha256", Sha256::of(run.config_yaml));
  w.attr(root, "data_sha256", w.data_digest());
}

std::unique_ptr<FileImage> build_file(const RunRecord& run, const std::string& name) {
  auto image = std::make_unique<FileImage>();  // first: freed after the file is closed
  Handle file = create_file(name, data_bytes(run) + (std::size_t{64} << 10) * (run.stages.size() + 1), *image);
  const Writer w;  // after the file: on an error its open datasets close first
  const UntimedDefaultDcpl untimed(w);
  {
    const Group root{checked(H5Gopen2(file.get(), "/", H5P_DEFAULT), H5Gclose, "open root group"),
                     "/"};
    write_root_attributes(w, root, run);
    const Group stages = w.group(root, "stages");
    for (std::size_t i = 0; i < run.stages.size(); ++i) write_stage(w, stages, i, run.stages[i]);
    write_digests(w, root, run);
    w.finish_datasets();
  }
  take_image(file, *image);
  return image;
}

std::unique_ptr<FileImage> build_summary_file(const std::vector<SummaryRow>& rows,
                                              const std::string& name) {
  auto image = std::make_unique<FileImage>();  // first: freed after the file is closed
  Handle file = create_file(name, rows.size() * 80, *image);
  const Writer w;  // after the file: on an error its open datasets close first
  {
    const Group root{checked(H5Gopen2(file.get(), "/", H5P_DEFAULT), H5Gclose, "open root group"), "/"};
    const auto n = static_cast<hsize_t>(rows.size());
    std::vector<std::uint64_t> seed;
    std::vector<std::int32_t> stage, stabilising, diverged;
    std::vector<std::int64_t> fss, interventions, fss_unfiltered, fss_certified;
    // The counts added after sim_time, in kSummaryHeader's order.
    struct Count {
      const char* name;
      std::int64_t SummaryRow::*member;
      std::vector<std::int64_t> values;
    };
    std::vector<Count> counts = {{"updates_accepted", &SummaryRow::updates_accepted, {}},
                                 {"rejected_rank_deficient", &SummaryRow::rejected_rank_deficient, {}},
                                 {"rejected_ill_conditioned", &SummaryRow::rejected_ill_conditioned, {}},
                                 {"rejected_non_finite", &SummaryRow::rejected_non_finite, {}},
                                 {"rejected_singular_H_uu", &SummaryRow::rejected_singular_huu, {}},
                                 {"rejected_indefinite_H_uu", &SummaryRow::rejected_indefinite_huu, {}},
                                 {"filter_approve", &SummaryRow::filter_approve, {}},
                                 {"filter_suggest", &SummaryRow::filter_suggest, {}},
                                 {"filter_backup", &SummaryRow::filter_backup, {}},
                                 {"filter_last_resort", &SummaryRow::filter_last_resort, {}}};
    std::vector<double> gain, subopt, rmse, wall, sim_time;
    std::vector<std::string> config;
    for (const auto& r : rows) {
      seed.push_back(r.seed);
      stage.push_back(r.stage);
      stabilising.push_back(r.stabilising ? 1 : 0);
      fss.push_back(r.fss_entries);
      interventions.push_back(r.interventions);
      fss_unfiltered.push_back(r.fss_unfiltered);
      fss_certified.push_back(r.fss_certified);
      gain.push_back(r.gain_error);
      subopt.push_back(r.cost_suboptimality);
      rmse.push_back(r.tracking_rmse);
      wall.push_back(r.wall_seconds);
      diverged.push_back(r.diverged ? 1 : 0);
      sim_time.push_back(r.sim_time);
      for (Count& c : counts) c.values.push_back(r.*c.member);
      config.push_back(r.config);
    }
    w.dataset(root, "seed", H5T_STD_U64LE, H5T_NATIVE_UINT64, {n}, seed.data());
    w.dataset(root, "stage", H5T_STD_I32LE, H5T_NATIVE_INT32, {n}, stage.data());
    w.dataset(root, "stabilising", H5T_STD_I32LE, H5T_NATIVE_INT32, {n}, stabilising.data());
    w.dataset(root, "gain_error", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, gain.data());
    w.dataset(root, "cost_suboptimality", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, subopt.data());
    w.dataset(root, "fss_entries", H5T_STD_I64LE, H5T_NATIVE_INT64, {n}, fss.data());
    w.dataset(root, "tracking_rmse", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, rmse.data());
    w.dataset(root, "wall_seconds", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, wall.data());
    w.dataset(root, "interventions", H5T_STD_I64LE, H5T_NATIVE_INT64, {n}, interventions.data());
    w.dataset(root, "fss_unfiltered", H5T_STD_I64LE, H5T_NATIVE_INT64, {n}, fss_unfiltered.data());
    w.dataset(root, "fss_certified", H5T_STD_I64LE, H5T_NATIVE_INT64, {n}, fss_certified.data());
    w.dataset(root, "diverged", H5T_STD_I32LE, H5T_NATIVE_INT32, {n}, diverged.data());
    w.dataset(root, "sim_time", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, sim_time.data());
    for (const Count& c : counts)
      w.dataset(root, c.name, H5T_STD_I64LE, H5T_NATIVE_INT64, {n}, c.values.data());
    // One variable-length string per row, as a dataset: an attribute holds at most 64 KiB (16
    // bytes per string here), which ended summary.h5 at 4096 rows.
    {
      std::vector<const char*> texts;
      texts.reserve(config.size());
      for (const std::string& c : config) texts.push_back(c.c_str());
      Handle string_type = checked(H5Tcopy(H5T_C_S1), H5Tclose, "/config: string type");
      check(H5Tset_size(string_type.get(), H5T_VARIABLE), "/config: string type");
      check(H5Tset_cset(string_type.get(), H5T_CSET_UTF8), "/config: string type");
      Handle space = checked(H5Screate_simple(1, &n, nullptr), H5Sclose, "/config: create dataspace");
      Handle set = checked(H5Dcreate2(root.id(), "config", string_type.get(), space.get(), H5P_DEFAULT,
                                      H5P_DEFAULT, H5P_DEFAULT),
                           H5Dclose, "/config: create dataset");
      if (n > 0)
        check(H5Dwrite(set.get(), string_type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, texts.data()),
              "/config: write dataset");
      check(set.close(), "/config: close dataset");
    }
    w.finish_datasets();
  }
  take_image(file, *image);
  return image;
}

/// Builds the image with `build(name)` and writes it atomically to `path`.
template <class Build>
void write_atomically(const std::string& path, Build&& build) {
  // Held through the rename, so two writers of one path (same temporary) cannot interleave.
  const std::lock_guard<std::mutex> lock(detail::library_mutex());
  std::unique_ptr<FileImage> image;
  try {
    const detail::SilenceErrors silence;
    // Not `path` itself: H5Fcreate first opens an existing file of that name without truncation,
    // and the core driver reads all of it into memory (a 300 MB file at --out cost 300 MB). A
    // name below `path` never names a file (it is a regular file, or absent).
    image = build(path + "/.scl-in-memory-image");
  } catch (const detail::Hdf5Error& e) {
    throw RunError(fmt::format("{}: cannot write result: {}", path, e.what()));
  }
  detail::write_file_atomically(path, image->data(), image->size(), "result");
}

}  // namespace

void write_hdf5(const RunRecord& run, const std::string& path) {
  require(run.stages.size() <= static_cast<std::size_t>(std::numeric_limits<int>::max()), path,
          "too many stages");
  for (std::size_t i = 0; i < run.stages.size(); ++i) validate_stage(run.stages[i], i, path);
  write_atomically(path, [&](const std::string& name) { return build_file(run, name); });
}

void write_summary_hdf5(const std::vector<SummaryRow>& rows, const std::string& path) {
  write_atomically(path, [&](const std::string& name) { return build_summary_file(rows, name); });
}

// ---------------------------------------------------------------------------------------------
// Streamed writes (ResultStream).

namespace {

/// A chunked dataset of a streamed series, extended by each block: rows of `row_` elements (the
/// extents after the first). Its digest (detail::dataset_digest) is computed as the blocks arrive
/// for the expected final extent and recomputed from the file if the series ends elsewhere. A
/// series without columns has no chunks: it is created at finish() with its final extent.
class StreamedDataset {
 public:
  StreamedDataset() = default;
  StreamedDataset(const StreamedDataset&) = delete;
  StreamedDataset& operator=(const StreamedDataset&) = delete;

  /// `fill`: an integer series' usual value (e.g. -1 for safety/mode without a filter). The
  /// dataset's fill value is set to it and a block of nothing else is not written: its chunk
  /// stays unallocated, which every reader (libhdf5) reads as the fill value. Same values, same
  /// digest, no bytes and no filter pass for the series a stage does not use.
  void create(const Group& parent, const std::string& name, hid_t file_type, hid_t mem_type,
              std::initializer_list<hsize_t> row, hsize_t chunk_rows, hsize_t expected_rows,
              bool compress, int level, std::optional<std::int32_t> fill = std::nullopt) {
    parent_ = &parent;
    name_ = name;
    path_ = parent.child(name);
    file_type_ = file_type;
    mem_type_ = mem_type;
    rank_ = 1 + static_cast<int>(row.size());
    dims_[0] = 0;
    row_elems_ = 1;
    int i = 1;
    for (hsize_t d : row) {
      dims_[i++] = d;
      row_elems_ *= d;
    }
    row_bytes_ = row_elems_ * H5Tget_size(mem_type);
    expected_ = expected_rows;
    put(static_cast<std::uint64_t>(rank_));
    put(expected_rows);
    for (int j = 1; j < rank_; ++j) put(dims_[j]);
    if (row_elems_ == 0) return;  // no chunks; created by finish()
    hsize_t max_dims[H5S_MAX_RANK], chunk[H5S_MAX_RANK];
    for (int j = 0; j < rank_; ++j) max_dims[j] = chunk[j] = dims_[j];
    max_dims[0] = H5S_UNLIMITED;
    chunk[0] = std::max<hsize_t>(1, chunk_rows);
    Handle space = checked(H5Screate_simple(rank_, dims_, max_dims), H5Sclose, path_ + ": create dataspace");
    Handle dcpl = checked(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, path_ + ": create dataset property list");
    check(H5Pset_obj_track_times(dcpl.get(), false), path_ + ": disable dataset timestamps");
    check(H5Pset_chunk(dcpl.get(), rank_, chunk), path_ + ": set chunks");
    if (compress) {
      check(H5Pset_shuffle(dcpl.get()), path_ + ": set shuffle filter");
      check(H5Pset_deflate(dcpl.get(), static_cast<unsigned>(level)), path_ + ": set deflate filter");
    }
    fill_bytes_ = 0;
    if (fill) {
      const std::size_t size = H5Tget_size(mem_type);
      if (H5Tget_class(mem_type) != H5T_INTEGER || (size != 1 && size != 4) || row_elems_ != 1)
        detail::fail(path_ + ": a fill value is for one-column int8 or int32 series");
      check(H5Pset_fill_value(dcpl.get(), H5T_NATIVE_INT32, &*fill), path_ + ": set fill value");
      const auto v8 = static_cast<std::int8_t>(*fill);
      const std::int32_t v32 = *fill;
      std::memcpy(fill_pattern_, size == 1 ? static_cast<const void*>(&v8) : static_cast<const void*>(&v32), size);
      fill_bytes_ = size;
    } else if (!compress) {
      // No fill value and no filter: every row is written, so a chunk need not be filled first.
      // libhdf5 then writes a block straight from `data` into the file instead of zeroing a
      // chunk buffer (fresh pages), copying the block in and writing that.
      check(H5Pset_fill_time(dcpl.get(), H5D_FILL_TIME_NEVER), path_ + ": set fill time");
    }
    // No chunk cache: every block is written as whole chunks (stream_block_rows), straight to the
    // file; the cache would only hold memory.
    Handle dapl = checked(H5Pcreate(H5P_DATASET_ACCESS), H5Pclose, path_ + ": create access property list");
    check(H5Pset_chunk_cache(dapl.get(), 0, 0, 1.0), path_ + ": set chunk cache");
    set_ = checked(H5Dcreate2(parent.id(), name.c_str(), file_type, space.get(), H5P_DEFAULT, dcpl.get(),
                              dapl.get()),
                   H5Dclose, path_ + ": create dataset");
  }

  /// Appends `rows` rows from contiguous row-major `data`. Allocates nothing of ours (libhdf5
  /// allocates inside).
  void append(const void* data, hsize_t rows) {
    if (rows == 0) return;
    hsize_t start[H5S_MAX_RANK] = {}, count[H5S_MAX_RANK];
    start[0] = dims_[0];
    count[0] = rows;
    for (int j = 1; j < rank_; ++j) count[j] = dims_[j];
    dims_[0] += rows;
    if (dims_[0] <= expected_) {
      sha_.update(data, static_cast<std::size_t>(rows * row_bytes_));
    }
    if (row_elems_ == 0) return;
    if (H5Dset_extent(set_.get(), dims_) < 0) detail::fail(path_ + ": extend dataset");
    const hid_t file_space = H5Dget_space(set_.get());
    if (file_space < 0) detail::fail(path_ + ": dataspace");
    const Handle file_space_handle(file_space, H5Sclose);
    if (all_fill(data, rows)) return;  // the chunk stays unallocated: it reads as the fill value
    if (H5Sselect_hyperslab(file_space, H5S_SELECT_SET, start, nullptr, count, nullptr) < 0)
      detail::fail(path_ + ": select rows");
    const hid_t mem_space = H5Screate_simple(rank_, count, nullptr);
    if (mem_space < 0) detail::fail(path_ + ": memory dataspace");
    const Handle mem_space_handle(mem_space, H5Sclose);
    if (H5Dwrite(set_.get(), mem_type_, mem_space, file_space, H5P_DEFAULT, data) < 0)
      detail::fail(path_ + ": write rows");
  }

  /// The final extent is the rows appended: records the digest with `w` and closes the dataset.
  void finish(const Writer& w) {
    if (parent_ == nullptr) return;  // never created (a level without this series)
    if (row_elems_ == 0) {  // no columns: the dataset appears now, with its extent
      hsize_t* d = dims_;
      switch (rank_) {
        case 2: w.dataset(*parent_, name_, file_type_, mem_type_, {d[0], d[1]}, nullptr); break;
        case 3: w.dataset(*parent_, name_, file_type_, mem_type_, {d[0], d[1], d[2]}, nullptr); break;
        default: w.dataset(*parent_, name_, file_type_, mem_type_, {d[0]}, nullptr); break;
      }
      parent_ = nullptr;
      return;
    }
    w.set_digest(path_, dims_[0] == expected_ ? sha_.hex() : digest_from_file());
    check(set_.close(), path_ + ": close dataset");
    parent_ = nullptr;
  }

 private:
  /// True if the block is the fill value throughout (a dataset with a fill value only).
  bool all_fill(const void* data, hsize_t rows) const {
    if (fill_bytes_ == 0) return false;
    const auto* p = static_cast<const unsigned char*>(data);
    for (hsize_t i = 0; i < rows; ++i, p += fill_bytes_)
      if (std::memcmp(p, fill_pattern_, fill_bytes_) != 0) return false;
    return true;
  }

  void put(std::uint64_t v) { detail::digest_u64(sha_, v); }

  /// detail::dataset_digest of the rows written, read back chunk by chunk (a stage that ended
  /// before its expected extent: interrupted, diverged, or fewer updates than epochs).
  std::string digest_from_file() {
    Sha256 h;
    detail::digest_u64(h, static_cast<std::uint64_t>(rank_));
    for (int j = 0; j < rank_; ++j) detail::digest_u64(h, dims_[j]);
    const hsize_t block = std::max<hsize_t>(1, (hsize_t{4} << 20) / std::max<hsize_t>(1, row_bytes_));
    std::vector<unsigned char> buffer(static_cast<std::size_t>(std::min(block, dims_[0]) * row_bytes_));
    Handle file_space = checked(H5Dget_space(set_.get()), H5Sclose, path_ + ": dataspace");
    for (hsize_t first = 0; first < dims_[0]; first += block) {
      hsize_t start[H5S_MAX_RANK] = {}, count[H5S_MAX_RANK];
      start[0] = first;
      count[0] = std::min(block, dims_[0] - first);
      for (int j = 1; j < rank_; ++j) count[j] = dims_[j];
      check(H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start, nullptr, count, nullptr),
            path_ + ": select rows");
      Handle mem_space = checked(H5Screate_simple(rank_, count, nullptr), H5Sclose, path_ + ": memory dataspace");
      check(H5Dread(set_.get(), mem_type_, mem_space.get(), file_space.get(), H5P_DEFAULT, buffer.data()),
            path_ + ": read back rows");
      h.update(buffer.data(), static_cast<std::size_t>(count[0] * row_bytes_));
    }
    return h.hex();
  }

  const Group* parent_{nullptr};
  std::string name_, path_;
  hid_t file_type_{-1}, mem_type_{-1};
  int rank_{1};
  hsize_t dims_[H5S_MAX_RANK] = {};
  hsize_t row_elems_{0}, row_bytes_{0}, expected_{0};
  unsigned char fill_pattern_[4] = {};
  std::size_t fill_bytes_{0};  ///< 0: no fill value
  Sha256 sha_;
  Handle set_;
};

}  // namespace

constexpr unsigned kChunkBTreeK = 4;

class ResultStream::Impl {
 public:
  Impl(const std::string& path, std::uint64_t reserve, const StreamOptions& options)
      : path_(path), tmp_(fmt::format("{}.tmp.{}", path, ::getpid())), options_(options) {
    const auto fail = [&](const char* step, int err) {
      throw RunError(fmt::format("{}: cannot write result: {} {}: {}", path_, step, tmp_, error_text(err)));
    };
    // RLIMIT_FSIZE is not checked by a reservation that keeps the size: check it here (the
    // writes beyond it would fail inside libhdf5 with EFBIG).
    if (const std::uint64_t limit = detail::file_size_limit(); reserve > limit)
      throw RunError(fmt::format("{}: cannot write result: reserve {} bytes for {}: {} (RLIMIT_FSIZE is {} bytes)",
                                 path_, reserve, tmp_, error_text(EFBIG), limit));
    try {
      guarded([&] {
        writer_ = std::make_unique<Writer>();
        Handle fcpl = checked(H5Pcreate(H5P_FILE_CREATE), H5Pclose, "create file creation property list");
        check(H5Pset_obj_track_times(fcpl.get(), false), "disable root group timestamps");
        // Chunk index B-tree nodes of 2·kChunkBTreeK entries: the default 32 allocates ~2.5 KB
        // per dataset even for one chunk (+5 % on a 150 s run); a long stage's ~100 chunks per
        // series still take two levels.
        check(H5Pset_istore_k(fcpl.get(), kChunkBTreeK), "set chunk index node size");
        Handle fapl = checked(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "create file access property list");
        check(H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG), "set file close degree");
        check(H5Pset_fapl_sec2(fapl.get()), "set file driver");
        file_ = checked(H5Fcreate(tmp_.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()), H5Fclose,
                        "create file " + tmp_);
      });
    } catch (...) {
      abort();
      throw;
    }
    // The reservation: blocks for the whole file beyond its (still tiny) end, so that libhdf5's
    // writes need no new space (detail::reserve_space).
    fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CLOEXEC);
    if (fd_ < 0) {
      const int err = errno;
      abort();
      fail("open", err);
    }
    if (const int err = detail::reserve_space(fd_, reserve); err != 0) {
      abort();
      throw RunError(fmt::format("{}: cannot write result: reserve {} bytes for {}: {}", path_, reserve, tmp_,
                                 error_text(err)));
    }
    reserved_ = reserve;
    try {
      guarded([&] {
        root_ = Group{checked(H5Gopen2(file_.get(), "/", H5P_DEFAULT), H5Gclose, "open root group"), "/"};
        stages_ = writer_->group(root_, "stages");
      });
    } catch (...) {
      abort();
      throw;
    }
  }

  ~Impl() { abort(); }

  /// Runs `f` under lib/io's lock with HDF5's printing off; an HDF5 error becomes a RunError.
  template <class F>
  void guarded(F&& f) {
    const std::lock_guard<std::mutex> lock(detail::library_mutex());
    const detail::SilenceErrors silence;
    try {
      f();
    } catch (const detail::Hdf5Error& e) {
      throw RunError(fmt::format("{}: cannot write result: {}", path_, e.what()));
    }
  }

  void begin_stage(int index, const StageRecord& head, const experiment::StreamExpectation& expect) {
    guarded([&] {
      stage_ = std::make_unique<Stage>();
      Stage& st = *stage_;
      st.group = writer_->group(stages_, std::to_string(index));
      st.safety = writer_->group(st.group, "safety");
      st.sysid = writer_->group(st.group, "sysid");
      st.series = head.record.level != experiment::RecordLevel::kSummary;
      if (!st.series) return;
      st.kernel = writer_->group(st.group, "kernel");
      const auto N = static_cast<hsize_t>(expect.step_rows);
      const auto chunk = static_cast<hsize_t>(experiment::stream_block_rows(expect.step_rows, experiment::kStreamBlockRows));
      const bool f = options_.compress_floats, i = options_.compress_integers;
      const int level = options_.deflate_level;
      const auto cols = [](const experiment::RowMatrix& m) { return static_cast<hsize_t>(m.cols()); };
      const Group& g = st.group;
      st.t.create(g, "t", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {}, chunk, N, f, level);
      st.episode.create(g, "episode", H5T_STD_I32LE, H5T_NATIVE_INT32, {}, chunk, N, i, level, 0);
      st.x.create(g, "x", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {cols(head.x)}, chunk, N, f, level);
      st.x_meas.create(g, "x_meas", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {cols(head.x_meas)}, chunk, N, f, level);
      st.r.create(g, "r", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {cols(head.r)}, chunk, N, f, level);
      st.u.create(g, "u", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {cols(head.u)}, chunk, N, f, level);
      st.u_agent.create(g, "u_agent", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {cols(head.u_agent)}, chunk, N, f, level);
      st.cost.create(g, "cost", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {}, chunk, N, f, level);
      const Group& s = st.safety;
      // The filter's series: a stage without a filter writes none of their chunks (the values
      // Recorder gives them then: mode -1, backup_index -1, the others 0).
      st.mode.create(s, "mode", H5T_STD_I8LE, H5T_NATIVE_INT8, {}, chunk, N, i, level, -1);
      // As write_safety_series: the SSS has a column per restricted state (0 when the record has
      // no SSS columns of that count).
      const auto r = static_cast<hsize_t>(head.restricted_names.size());
      const hsize_t sss = cols(head.sss_lower) == r ? r : 0;
      st.sss_lower.create(s, "sss_lower", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {sss}, chunk, N, f, level);
      st.sss_upper.create(s, "sss_upper", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {sss}, chunk, N, f, level);
      st.backup_steps_left.create(s, "backup_steps_left", H5T_STD_I32LE, H5T_NATIVE_INT32, {}, chunk, N, i, level, 0);
      st.candidates_tried.create(s, "candidates_tried", H5T_STD_I32LE, H5T_NATIVE_INT32, {}, chunk, N, i, level, 0);
      st.backup_index.create(s, "backup_index", H5T_STD_I32LE, H5T_NATIVE_INT32, {}, chunk, N, i, level, -1);
      st.backup_source.create(s, "backup_source", H5T_STD_I8LE, H5T_NATIVE_INT8, {}, chunk, N, i, level, 0);
      const auto S = static_cast<hsize_t>(expect.sysid_rows);
      const auto sysid_chunk =
          static_cast<hsize_t>(experiment::stream_block_rows(expect.sysid_rows, experiment::kStreamBlockRows));
      const auto P = static_cast<hsize_t>(head.sysid_names.size());
      const Group& y = st.sysid;
      st.sysid_t.create(y, "t", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {}, sysid_chunk, S, f, level);
      st.estimate.create(y, "estimate", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {P}, sysid_chunk, S, f, level);
      st.bound.create(y, "bound", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {P}, sysid_chunk, S, f, level);
      st.coverage.create(y, "coverage", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {}, sysid_chunk, S, f, level);
      st.expected_updates = static_cast<hsize_t>(std::max<std::int64_t>(0, expect.update_rows));
      st.update_chunk =
          static_cast<hsize_t>(experiment::stream_block_rows(expect.update_rows, experiment::kStreamBlockUpdates));
    });
  }

  void steps(const StageRecord& b, std::int64_t count) {
    guarded([&] {
      Stage& st = *stage_;
      const auto n = static_cast<hsize_t>(count);
      st.t.append(b.t.data(), n);
      st.episode.append(b.episode.data(), n);
      st.x.append(b.x.data(), n);
      st.x_meas.append(b.x_meas.data(), n);
      st.r.append(b.r.data(), n);
      st.u.append(b.u.data(), n);
      st.u_agent.append(b.u_agent.data(), n);
      st.cost.append(b.cost.data(), n);
      st.mode.append(b.safety_mode.data(), n);
      st.sss_lower.append(b.sss_lower.data(), n);
      st.sss_upper.append(b.sss_upper.data(), n);
      st.backup_steps_left.append(b.backup_steps_left.data(), n);
      st.candidates_tried.append(b.candidates_tried.data(), n);
      st.backup_index.append(b.backup_index.data(), n);
      st.backup_source.append(b.backup_source.data(), n);
    });
  }

  void identifications(const StageRecord& b, std::int64_t count) {
    guarded([&] {
      Stage& st = *stage_;
      const auto n = static_cast<hsize_t>(count);
      st.sysid_t.append(b.sysid_t.data(), n);
      st.estimate.append(b.sysid_estimate.data(), n);
      st.bound.append(b.sysid_bound.data(), n);
      st.coverage.append(b.sysid_coverage.data(), n);
    });
  }

  void updates(const StageRecord& b, std::size_t count) {
    if (count == 0) return;
    guarded([&] {
      Stage& st = *stage_;
      if (!st.kernel_created) create_kernel(b, &b.updates.front());
      const KernelShape& k = st.kernel_shape;
      const auto hs = static_cast<std::size_t>(k.h_rows * k.h_cols), ks = static_cast<std::size_t>(k.k_rows * k.k_cols);
      if (st.u_t.size() < count) {  // sized for a block at the first one; a larger block is not reached
        for (auto* v : {&st.u_t, &st.u_condition, &st.u_gain_error, &st.u_radius}) v->resize(count);
        for (auto* v : {&st.u_status, &st.u_rank}) v->resize(count);
        st.u_H.resize(count * hs);
        st.u_K.resize(count * ks);
      }
      for (std::size_t j = 0; j < count; ++j) {
        const experiment::KernelUpdate& u = b.updates[j];
        st.u_t[j] = u.t;
        st.u_status[j] = u.status;
        st.u_rank[j] = u.rank;
        st.u_condition[j] = u.condition;
        st.u_gain_error[j] = u.gain_error;
        st.u_radius[j] = u.closed_loop_radius;
        Eigen::Map<RowMatrix>(st.u_H.data() + j * hs, k.h_rows, k.h_cols) = u.H;
        Eigen::Map<RowMatrix>(st.u_K.data() + j * ks, k.k_rows, k.k_cols) = u.K;
      }
      const auto n = static_cast<hsize_t>(count);
      st.k_t.append(st.u_t.data(), n);
      st.k_H.append(st.u_H.data(), n);
      st.k_K.append(st.u_K.data(), n);
      st.k_status.append(st.u_status.data(), n);
      st.k_condition.append(st.u_condition.data(), n);
      st.k_rank.append(st.u_rank.data(), n);
      st.k_gain_error.append(st.u_gain_error.data(), n);
      st.k_radius.append(st.u_radius.data(), n);
    });
  }

  void end_stage(const StageRecord& rec) {
    guarded([&] {
      const UntimedDefaultDcpl untimed(*writer_);  // within this hold of the mutex
      Stage& st = *stage_;
      if (st.series) {
        if (!st.kernel_created) create_kernel(rec, nullptr);
        for (StreamedDataset* d : {&st.t, &st.episode, &st.x, &st.x_meas, &st.r, &st.u, &st.u_agent, &st.cost,
                                   &st.mode, &st.sss_lower, &st.sss_upper, &st.backup_steps_left,
                                   &st.candidates_tried, &st.backup_index, &st.backup_source, &st.sysid_t,
                                   &st.estimate, &st.bound, &st.coverage, &st.k_t, &st.k_H, &st.k_K,
                                   &st.k_status, &st.k_condition, &st.k_rank, &st.k_gain_error, &st.k_radius})
          d->finish(*writer_);
      }
      const StreamedGroups groups{st.series ? &st.kernel : nullptr, &st.safety, &st.sysid};
      write_stage_body(*writer_, st.group, rec, &groups);
      writer_->finish_datasets();
      stage_.reset();
    });
  }

  void commit(const RunRecord& run) {
    guarded([&] {
      write_root_attributes(*writer_, root_, run);
      write_digests(*writer_, root_, run);
      writer_->finish_datasets();
      stages_ = Group{};
      root_ = Group{};
      check(file_.close(), "close file");
      writer_.reset();
    });
    release_reservation();
    if (std::rename(tmp_.c_str(), path_.c_str()) != 0) {
      const int err = errno;
      ::unlink(tmp_.c_str());
      throw RunError(fmt::format("{}: cannot write result: rename from {}: {}", path_, tmp_, error_text(err)));
    }
    committed_ = true;
  }

  const std::string& temporary() const { return tmp_; }

 private:
  struct Stage {
    Group group, kernel, safety, sysid;
    bool series{false};
    StreamedDataset t, episode, x, x_meas, r, u, u_agent, cost;
    StreamedDataset mode, sss_lower, sss_upper, backup_steps_left, candidates_tried, backup_index, backup_source;
    StreamedDataset sysid_t, estimate, bound, coverage;
    StreamedDataset k_t, k_H, k_K, k_status, k_condition, k_rank, k_gain_error, k_radius;
    bool kernel_created{false};
    KernelShape kernel_shape{0, 0, 0, 0};
    hsize_t expected_updates{0}, update_chunk{1};
    std::vector<double> u_t, u_condition, u_gain_error, u_radius, u_H, u_K;  ///< a block, row-major
    std::vector<std::int32_t> u_status, u_rank;
  };

  /// kernel/{t,H,K,status,condition,rank,gain_error,closed_loop_radius}, shaped by the first
  /// update (or, without one, as write_kernel_updates does); staging buffers for one block.
  void create_kernel(const StageRecord& s, const experiment::KernelUpdate* first) {
    Stage& st = *stage_;
    st.kernel_shape = kernel_shape(s, first);
    const KernelShape& k = st.kernel_shape;
    const hsize_t U = st.expected_updates, c = st.update_chunk;
    const bool f = options_.compress_floats, i = options_.compress_integers;
    const int level = options_.deflate_level;
    const Group& g = st.kernel;
    st.k_t.create(g, "t", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {}, c, U, f, level);
    st.k_H.create(g, "H", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
                  {static_cast<hsize_t>(k.h_rows), static_cast<hsize_t>(k.h_cols)}, c, U, f, level);
    st.k_K.create(g, "K", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
                  {static_cast<hsize_t>(k.k_rows), static_cast<hsize_t>(k.k_cols)}, c, U, f, level);
    st.k_status.create(g, "status", H5T_STD_I32LE, H5T_NATIVE_INT32, {}, c, U, i, level);
    st.k_condition.create(g, "condition", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {}, c, U, f, level);
    st.k_rank.create(g, "rank", H5T_STD_I32LE, H5T_NATIVE_INT32, {}, c, U, i, level);
    st.k_gain_error.create(g, "gain_error", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {}, c, U, f, level);
    st.k_radius.create(g, "closed_loop_radius", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {}, c, U, f, level);
    const auto block = static_cast<std::size_t>(c);
    for (auto* v : {&st.u_t, &st.u_condition, &st.u_gain_error, &st.u_radius}) v->resize(block);
    for (auto* v : {&st.u_status, &st.u_rank}) v->resize(block);
    st.u_H.resize(block * static_cast<std::size_t>(k.h_rows * k.h_cols));
    st.u_K.resize(block * static_cast<std::size_t>(k.k_rows * k.k_cols));
    st.kernel_created = true;
  }

  /// Frees the reserved blocks beyond the file's end (detail::release_space) and closes it.
  void release_reservation() {
    if (fd_ < 0) return;
    if (reserved_ > 0) detail::release_space(fd_);
    ::close(fd_);
    fd_ = -1;
  }

  /// Not committed: closes everything and removes the temporary.
  void abort() noexcept {
    if (committed_) return;
    try {
      const std::lock_guard<std::mutex> lock(detail::library_mutex());
      const detail::SilenceErrors silence;
      stage_.reset();
      stages_ = Group{};
      root_ = Group{};
      writer_.reset();  // its open datasets before the file
      file_.close();
    } catch (...) {
    }
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
    ::unlink(tmp_.c_str());
    committed_ = true;  // nothing left to undo
  }

  std::string path_, tmp_;
  StreamOptions options_;
  Handle file_;  // first: closed last
  std::unique_ptr<Writer> writer_;
  Group root_, stages_;
  std::unique_ptr<Stage> stage_;
  int fd_{-1};
  std::uint64_t reserved_{0};
  bool committed_{false};
};

ResultStream::ResultStream(const std::string& path, std::uint64_t reserve, const StreamOptions& options)
    : impl_(std::make_unique<Impl>(path, reserve, options)) {}
ResultStream::~ResultStream() = default;
void ResultStream::begin_stage(int index, const StageRecord& head, const experiment::StreamExpectation& expect) {
  impl_->begin_stage(index, head, expect);
}
void ResultStream::steps(const StageRecord& block, std::int64_t count) { impl_->steps(block, count); }
void ResultStream::identifications(const StageRecord& block, std::int64_t count) {
  impl_->identifications(block, count);
}
void ResultStream::updates(const StageRecord& block, std::size_t count) { impl_->updates(block, count); }
void ResultStream::end_stage(int /*index*/, const StageRecord& rec) { impl_->end_stage(rec); }
void ResultStream::commit(const RunRecord& run) { impl_->commit(run); }
const std::string& ResultStream::temporary() const { return impl_->temporary(); }

void ensure_writable(const std::string& path) {
  namespace fs = std::filesystem;
  fs::path dir = fs::path(path).parent_path();
  if (dir.empty()) dir = ".";
  const auto fail = [&](int err) {
    throw InputError(
        fmt::format("{}: output directory cannot be written: {}", dir.string(), error_text(err)));
  };
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) fail(ec.value());
  if (!fs::is_directory(dir, ec)) fail(ENOTDIR);
  const std::string probe = (dir / fmt::format(".scl-probe.{}", ::getpid())).string();
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) fail(errno);
  ::close(fd);
  ::unlink(probe.c_str());
}

}  // namespace scl::io
