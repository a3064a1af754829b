#include "io/hdf5_writer.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <filesystem>
#include <initializer_list>
#include <limits>
#include <map>
#include <system_error>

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
        string_(checked(H5Tcopy(H5T_C_S1), H5Tclose, "create string type")) {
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
                                    dcpl_.get(), H5P_DEFAULT),
                         H5Dclose, path + ": create dataset");
    hsize_t count = 1;
    for (hsize_t d : dims) count *= d;
    digests_[path] = detail::dataset_digest(dims.begin(), dims.size(), data,
                                            count * H5Tget_size(mem_type));
    if (count > 0) {
      check(H5Dwrite(set.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data),
            path + ": write dataset");
    }
    check(set.close(), path + ": close dataset");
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
    const std::string what = fmt::format("{}: write attribute '{}'", where, name);
    Handle space = checked(H5Screate(H5S_SCALAR), H5Sclose, what);
    Handle attr = checked(H5Acreate2(obj, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT),
                          H5Aclose, what);
    check(H5Awrite(attr.get(), mem_type, value), what);
    check(attr.close(), what);
  }

  /// data_sha256: the digest of every dataset written so far (detail::combine_digests).
  std::string data_digest() const { return detail::combine_digests(digests_); }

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
    const std::string what = fmt::format("{}: write attribute '{}'", g.path, name);
    const hsize_t size = values.size();
    Handle space = checked(H5Screate_simple(1, &size, nullptr), H5Sclose, what);
    Handle attr =
        checked(H5Acreate2(g.id(), name, string_.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
                H5Aclose, what);
    if (size > 0) {
      std::vector<const char*> texts;
      texts.reserve(values.size());
      for (const std::string& v : values) texts.push_back(v.c_str());
      check(H5Awrite(attr.get(), string_.get(), texts.data()), what);
    }
    check(attr.close(), what);
  }

 private:
  Handle dcpl_;
  Handle gcpl_;
  Handle string_;
  mutable std::map<std::string, std::string> digests_;  ///< dataset path -> its digest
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

/// Opens a dataset written before, to attach attributes to it.
Group open_dataset(const Group& parent, const std::string& name) {
  return Group{checked(H5Dopen2(parent.id(), name.c_str(), H5P_DEFAULT), H5Dclose,
                       parent.child(name) + ": open dataset"),
               parent.child(name)};
}

/// `columns` and `units` (one per column) on the time series `name`.
void describe_series(const Writer& w, const Group& parent, const std::string& name,
                     const std::vector<std::string>& columns,
                     const std::vector<std::string>& units) {
  const Group d = open_dataset(parent, name);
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
  w.attr(open_dataset(g, "t"), "units", std::string("s"));
  const Group d = open_dataset(g, "status");
  w.attr(d, "legend", status_legend());
  w.attr(d, "description",
         std::string("agent::UpdateStatus, legend[status]: 1 accepted (kernel updated); "
                     "any other value rejected, kernel kept"));
}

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

  w.attr(open_dataset(g, "t"), "units", std::string("s"));
  if (matrices) {
    const Group d = open_dataset(g, "H");
    w.attr(d, "rows", s.kernel_names);
    w.attr(d, "columns", s.kernel_names);
    w.attr(d, "description",
           std::string("kernel H after each attempt, Q(Z) = Z'H Z, Z = [x; r; u_a]"));
  }
  if (matrices) {
    const Group d = open_dataset(g, "K");
    std::vector<std::string> columns = s.state_names;
    columns.insert(columns.end(), s.reference_names.begin(), s.reference_names.end());
    w.attr(d, "rows", s.agent_input_names);
    w.attr(d, "columns", columns);
    w.attr(d, "description", std::string("agent gain after each attempt, u_a = -K [x; r]"));
  }
  {
    const Group d = open_dataset(g, "status");
    w.attr(d, "legend", status_legend());
    w.attr(d, "description",
           std::string("agent::UpdateStatus, legend[status]: 1 accepted (kernel updated); "
                       "any other value rejected, kernel kept"));
  }
}

void write_safety_series(const Writer& w, const Group& safety, const StageRecord& s,
                         std::int64_t rows);

void write_stage(const Writer& w, const Group& stages, std::size_t i, const StageRecord& s) {
  const Group g = w.group(stages, std::to_string(i));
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
  if (series) {
    w.dataset(g, "t", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {N}, s.t.data());
    w.dataset(g, "episode", H5T_STD_I32LE, H5T_NATIVE_INT, {N}, s.episode.data());
    w.series(g, "x", s.x, rows);
    w.series(g, "x_meas", s.x_meas, rows);
    w.series(g, "r", s.r, rows);
    w.series(g, "u", s.u, rows);
    w.series(g, "u_agent", s.u_agent, rows);
    w.dataset(g, "cost", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {N}, s.cost.data());
    w.attr(open_dataset(g, "t"), "units", std::string("s"));
    describe_series(w, g, "x", s.state_names, state_units(s));
    describe_series(w, g, "x_meas", s.state_names, state_units(s));
    describe_series(w, g, "r", s.reference_names, reference_units(s));
    describe_series(w, g, "u", s.input_names, input_units(s.input_names));
    describe_series(w, g, "u_agent", s.input_names, input_units(s.input_names));
    w.attr(open_dataset(g, "cost"), "definition", std::string(kCostDefinition));
  }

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
    const Group safety = w.group(g, "safety");
    w.attr(safety, "restricted_names", s.restricted_names);
    w.attr(safety, "backup_source_names",
           std::vector<std::string>{"none", "agent_gain", "stored", "perturbed", "random", "model_gain", "held_policy"});
    if (series) write_safety_series(w, safety, s, rows);
  }
  {
    const Group sysid = w.group(g, "sysid");
    const auto S = static_cast<hsize_t>(s.sysid_rows);
    const auto P = static_cast<hsize_t>(s.sysid_names.size());
    w.attr(sysid, "parameter_names", s.sysid_names);
    if (series) {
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

/// Creates the file in memory; `increment` is the image's growth step.
Handle create_file(const std::string& name, std::size_t increment) {
  Handle fcpl = checked(H5Pcreate(H5P_FILE_CREATE), H5Pclose, "create file creation property list");
  check(H5Pset_obj_track_times(fcpl.get(), false), "disable root group timestamps");
  Handle fapl = checked(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "create file access property list");
  check(H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG), "set file close degree");
  constexpr std::size_t kMiB = std::size_t{1} << 20;
  increment = std::max(kMiB, (increment + kMiB - 1) / kMiB * kMiB);
  check(H5Pset_fapl_core(fapl.get(), increment, /*backing_store=*/false), "set in-memory file driver");
  return checked(H5Fcreate(name.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()), H5Fclose,
                 "create file");
}

/// The image of the finished file; closes it. Without the explicit flush libhdf5 1.10.8 returns
/// an image whose superblock still has the end-of-file address of before the last objects (not
/// readable); after it, the image equals the file a close would leave.
std::vector<unsigned char> take_image(Handle& file) {
  check(H5Fflush(file.get(), H5F_SCOPE_GLOBAL), "flush file");
  const ssize_t size = H5Fget_file_image(file.get(), nullptr, 0);
  if (size < 0) detail::fail("get file image size");
  std::vector<unsigned char> image(static_cast<std::size_t>(size));
  if (H5Fget_file_image(file.get(), image.data(), image.size()) != size) detail::fail("get file image");
  check(file.close(), "close file");
  return image;
}

std::vector<unsigned char> build_file(const RunRecord& run, const std::string& name) {
  const Writer w;
  Handle file = create_file(name, data_bytes(run) + (std::size_t{64} << 10) * (run.stages.size() + 1));
  {
    const Group root{checked(H5Gopen2(file.get(), "/", H5P_DEFAULT), H5Gclose, "open root group"),
                     "/"};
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
    const Group stages = w.group(root, "stages");
    for (std::size_t i = 0; i < run.stages.size(); ++i) write_stage(w, stages, i, run.stages[i]);
    // Provenance and integrity (read_summary, verify_result): what made the run, and a digest
    // of every dataset's shape and bytes.
    w.attr(root, "config_sha256", Sha256::of(run.config_yaml));
    w.attr(root, "data_sha256", w.data_digest());
  }
  return take_image(file);
}

std::vector<unsigned char> build_summary_file(const std::vector<SummaryRow>& rows,
                                              const std::string& name) {
  const Writer w;
  Handle file = create_file(name, rows.size() * 80);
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
  }
  return take_image(file);
}

/// Builds the image with `build(name)` and writes it atomically to `path`.
template <class Build>
void write_atomically(const std::string& path, Build&& build) {
  // Held through the rename, so two writers of one path (same temporary) cannot interleave.
  const std::lock_guard<std::mutex> lock(detail::library_mutex());
  std::vector<unsigned char> image;
  try {
    const detail::SilenceErrors silence;
    // Not `path` itself: H5Fcreate first opens an existing file of that name without truncation,
    // and the core driver reads all of it into memory (a 300 MB file at --out cost 300 MB). A
    // name below `path` never names a file (it is a regular file, or absent).
    image = build(path + "/.scl-in-memory-image");
  } catch (const detail::Hdf5Error& e) {
    throw RunError(fmt::format("{}: cannot write result: {}", path, e.what()));
  }
  detail::write_file_atomically(path, image.data(), image.size(), "result");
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
