#pragma once
// The run result file (SPEC §9): one HDF5 file per run, written atomically. The names of groups,
// datasets and attributes are a contract with the analysis scripts; see write_hdf5 for the
// layout. HDF5 itself is confined to lib/io/*.cpp.
#include <cstdint>
#include <limits>
#include <memory>
#include <string>

#include "io/summary_table.hpp"
#include <vector>

#include "experiment/record.hpp"

namespace scl::io {

/// Writes `run` to `path` atomically: the file is built in memory by libhdf5 (core driver, no
/// backing store), written with write(2) into "<path>.tmp.<pid>" in the same directory, closed
/// and renamed into place. On any failure (a full disk, a file size limit, a vanished directory)
/// the temporary is removed and no new file appears at `path` (an existing file there is left
/// untouched); libhdf5 never sees the I/O error, which 1.10 cannot recover from (see the .cpp).
///
/// Layout. Root attributes: `scl_version`, `seed` (uint64), `config` (resolved YAML),
/// `config_name`, `complete` (int 0/1), `stage_count` (int), `record_level` (the stages' common
/// level or "mixed"), `config_sha256` (SHA-256 of `config`,
/// hex) and `data_sha256` (SHA-256 over every dataset's path, shape and bytes; verify_result). Group `/stages/<i>` with attributes
/// `name`, the name lists (`state_names`, `input_names`, `reference_names`, `agent_input_names`,
/// `kernel_names`, `tracking_names`, `supervisor_input_names`; variable-length string arrays),
/// `dt`, `seed` (uint64), `steps` (int64), `record_level` ("full", "decimated", "summary"),
/// `record_every` (int64) and the StageMetrics fields (bools as int 0/1, counts as
/// int64, `note` as string); datasets `t`, `episode`, `x`, `x_meas`, `r`, `u`, `u_agent`, `cost`,
/// `safety/mode` (first `steps` rows), `kernel/{t,H,K,status,condition,gain_error,
/// closed_loop_radius}` (one entry per update), `initial_H`, `final_H`, `final_K`, `optimum/{K,H}`
/// (0x0 when the DARE failed), `supervisor/K` (0 x (n+p) without a supervisor),
/// `metrics/tracking_rmse`, and zero-extent placeholders `sysid/{t,estimate,bound}`,
/// `safety/{sss_lower,sss_upper}`. Matrices are stored row-major as written on paper. Datasets
/// written by write_hdf5 are contiguous and uncompressed; a ResultStream (scl run and sweep) writes
/// the growing series (`t` … `cost`, `safety/{mode,sss_*,backup_*,candidates_tried}`,
/// `sysid/{t,estimate,bound,coverage}`, `kernel/*` but at the summary level) as chunked datasets,
/// one chunk per block of rows (experiment::stream_block_rows: ≤ 16384 rows, ≤ 256 updates), the
/// integer ones with shuffle + deflate (StreamOptions), with the same values and `data_sha256`.
/// Object timestamps are off, so the same record gives a byte-identical file.
///
/// Record levels (StageRecord::record): at `decimated` the per-step datasets have
/// record.rows(steps) rows (row j is step j · every); at `summary` the per-step datasets
/// (`t` … `cost`, `safety/{mode,sss_*,backup_*,candidates_tried}`, `sysid/{t,estimate,bound,
/// coverage}`) are absent and `kernel/` holds only `t`, `status`, `gain_error`. Both add `sysid/{final_estimate,final_bound}` (the
/// identifier's last model) when there is one. Full files have the layout above unchanged.
///
/// An empty `safety_mode` is written as `steps` entries of -1 (no safety filter).
/// Thread-safe: calls from several threads (to different paths) are serialised inside lib/io.
/// @throws scl::RunError "<path>: cannot write result: <step> <file>: <strerror>" on an I/O
///   failure (step create, write, close or rename), "<path>: cannot write result: <what>: <HDF5
///   reason>" if libhdf5 fails to build the file, or "<path>: inconsistent record: <rule>" when
///   the record's sizes contradict each other (checked before anything is written).
void write_hdf5(const experiment::RunRecord& run, const std::string& path);

/// How a ResultStream stores its streamed series.
struct StreamOptions {
  /// shuffle + deflate on the floating-point series (t, x, x_meas, r, u, u_agent, cost, the SSS,
  /// sysid, kernel): off by default, since the noisy doubles gain 1.2-1.4x (3x noise-free) for
  /// 6-100 % more CPU (docs/campaigns.md, "Streamed writes").
  bool compress_floats{false};
  /// shuffle + deflate on the integer series (episode, safety/*, kernel/status and rank): on,
  /// since they are nearly constant (10-100x smaller) and cheap to compress.
  bool compress_integers{true};
  int deflate_level{1};
};

/// Writes a run's result file while the run goes: an experiment::RecordSink (RunOptions::sink)
/// that appends each block of a stage's per-step series, identification rows and kernel updates
/// to chunked datasets of "<path>.tmp.<pid>" (the sec2 driver: a real file), then commit() writes
/// the root attributes and the digests, closes the file and renames it to `path`. The file holds
/// the values write_hdf5 would write (bitwise; only the streamed datasets' layout differs: chunked,
/// some compressed, see StreamOptions) and the same `data_sha256`, digested as the blocks arrive
/// (re-read from the file only for a stage that ended early).
///
/// Failure: libhdf5 1.10 cannot recover from an I/O error inside it (see write_hdf5), so the
/// constructor reserves `reserve` bytes for the temporary before any work (fallocate, kept size;
/// refused with the strerror of ENOSPC or EFBIG, the latter when RLIMIT_FSIZE is below it):
/// with `reserve` an upper estimate of the file (experiment::estimate_run_disk) libhdf5's writes
/// land in reserved blocks and do not fail for want of space. Any error (HDF5, rename) throws;
/// a stream destroyed without commit() (an exception, an interrupted sweep run) removes its
/// temporary, and nothing appears at `path`. A kill -9 leaves "<path>.tmp.<pid>", which is never a
/// result (scl sweep --resume removes it; merge reads only "<name>-seed<N>.h5").
/// Thread-safe across streams (lib/io's mutex is taken per call).
class ResultStream final : public experiment::RecordSink {
 public:
  /// @throws scl::RunError "<path>: cannot write result: <step> <tmp>: <reason>".
  ResultStream(const std::string& path, std::uint64_t reserve, const StreamOptions& options = {});
  ~ResultStream() override;
  ResultStream(const ResultStream&) = delete;
  ResultStream& operator=(const ResultStream&) = delete;

  void begin_stage(int index, const experiment::StageRecord& head,
                   const experiment::StreamExpectation& expect) override;
  void steps(const experiment::StageRecord& block, std::int64_t count) override;
  void identifications(const experiment::StageRecord& block, std::int64_t count) override;
  void updates(const experiment::StageRecord& block, std::size_t count) override;
  void end_stage(int index, const experiment::StageRecord& rec) override;

  /// Writes the root attributes of `run` (whose stages went through this stream, in order) and
  /// the digests, closes the file and renames it to the path. @throws scl::RunError.
  void commit(const experiment::RunRecord& run);

  /// The temporary's name, "<path>.tmp.<pid>".
  const std::string& temporary() const;

 private:
  class Impl;
  std::unique_ptr<Impl> impl_;
};

/// Creates the parent directories of `path` if needed and checks that a file can be created
/// there (creates and removes a probe file).
/// @throws scl::InputError "<dir>: output directory cannot be written: <strerror>".
void ensure_writable(const std::string& path);

/// Per-stage metrics read back from a result file.
struct StageSummary {
  std::string name;
  bool stabilising{false};
  double gain_error{0.0};
  double cost_suboptimality{std::numeric_limits<double>::quiet_NaN()};  ///< NaN in older files
  long long fss_entries{0};
  long long interventions{0};
  long long fss_entries_unfiltered{0};  ///< 0 in files written before these attributes
  long long fss_entries_certified{0};
  double tracking_rmse{0.0};
  double wall_seconds{0.0};
  bool diverged{false};  ///< false in files written before this attribute
  double sim_time{0.0};  ///< s, steps · dt
  // 0 in files written before these attributes (StageMetrics has their meaning).
  long long updates_accepted{0};
  long long rejected_rank_deficient{0};
  long long rejected_ill_conditioned{0};
  long long rejected_non_finite{0};
  long long rejected_singular_huu{0};
  long long rejected_indefinite_huu{0};
  long long filter_approve{0};
  long long filter_suggest{0};
  long long filter_backup{0};
  long long filter_last_resort{0};
  /// What the file keeps of the stage (experiment::RecordSpec); "full" and 1 in files written
  /// before record levels.
  std::string record_level{"full"};
  long long record_every{1};
};

/// What read_summary returns; `complete` is false for an interrupted run.
struct RunSummary {
  std::uint64_t seed{0};
  std::string config_name;
  bool complete{false};
  std::string config_sha256;  ///< SHA-256 of the resolved config (`config`); "" in older files
  std::string data_sha256;    ///< digest of every dataset (see verify_result); "" in older files
  std::string record_level{"full"};  ///< the stages' common level, or "mixed"
  std::vector<StageSummary> stages;
};

/// Minimal reader for tooling and tests: the root attributes and per-stage metrics of a file
/// written by write_hdf5. An interrupted run (`complete` = 0) is read, not rejected.
/// @throws scl::RunError "<path>: not an scl result: <reason>" if the file cannot be opened or
///   lacks a required group or attribute (or one has the wrong type or shape).
RunSummary read_summary(const std::string& path);

/// Checks a result file's integrity: reads every dataset and compares the digest of their shapes
/// and bytes with the root attribute `data_sha256` written by write_hdf5. Returns "" when they
/// agree, else why not ("no data_sha256 attribute (written before scl 0.x)", "data_sha256
/// mismatch: the datasets were modified", an HDF5 error). Never throws for a bad file.
std::string verify_result(const std::string& path);

/// summary.h5: one dataset per summary column (config names as the variable-length string
/// dataset `config`); written atomically. @throws RunError.
void write_summary_hdf5(const std::vector<SummaryRow>& rows, const std::string& path);

}  // namespace scl::io
