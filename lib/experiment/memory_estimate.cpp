#include "experiment/memory_estimate.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "agent/q_learner.hpp"
#include "experiment/stage_runner.hpp"
#include "signal/reference.hpp"

namespace scl::experiment {
namespace {

// Heap bookkeeping per allocated block (glibc: 16 bytes header, 16-byte alignment), rounded up.
constexpr double kBlockOverhead = 32.0;

/// Saturating conversion: an estimate too large for 64 bits is "too large", not a wrap.
std::uint64_t to_bytes(double x) {
  if (!(x < 1.8e19)) return std::numeric_limits<std::uint64_t>::max();
  return static_cast<std::uint64_t>(std::ceil(x));
}

std::uint64_t add(std::uint64_t a, std::uint64_t b) {
  return a > std::numeric_limits<std::uint64_t>::max() - b
             ? std::numeric_limits<std::uint64_t>::max()
             : a + b;
}

}  // namespace

StageMemory estimate_stage_memory(const StageSpec& stage, Storage storage) {
  const bool streamed = storage == Storage::kStreamed;
  const plant::LtiModel model = build_plant(stage.plant, stage.dt);
  const signal::Reference reference(stage.reference, stage.dt);
  const double n = static_cast<double>(model.A.rows());
  const double m = static_cast<double>(model.B.cols());
  const double p = static_cast<double>(reference.names().size());
  const double ma = static_cast<double>(stage.task.agent_inputs.size());
  const double nx = n + p;
  const double d = nx + ma;
  const auto* sherpa = std::get_if<SherpaSpec>(&stage.safety);
  const double nr = sherpa != nullptr ? static_cast<double>(sherpa->restricted.size()) : 0.0;
  const double steps = static_cast<double>(stage.steps()) * static_cast<double>(stage.episodes);

  // Per step: doubles t, x, x_meas, r, u, u_agent, cost, sss_lower, sss_upper; int32 episode,
  // backup_steps_left, candidates_tried, backup_index; int8 safety_mode, backup_source.
  const double per_step = 8.0 * (1 + 2 * n + p + 2 * m + 1 + 2 * nr) + 4.0 * 4 + 2.0;
  // The rows the record level keeps (all, every N-th, none).
  const double rows_kept =
      static_cast<double>(stage.record.rows(stage.steps() * static_cast<std::int64_t>(stage.episodes)));
  // Streamed: one block of rows (experiment::stream_block_rows) at a time.
  const auto block_of = [](double rows, std::int64_t max) {
    return rows <= 0 ? 0.0 : static_cast<double>(stream_block_rows(static_cast<std::int64_t>(rows), max));
  };
  double record = (streamed ? block_of(rows_kept, kStreamBlockRows) : rows_kept) * per_step;
  // The file holds the same per-step bytes (the int32/int8 series included in per_step), and
  // in a streamed file an index entry per chunk of each of the 15 per-step datasets.
  double disk = rows_kept * per_step +
                15.0 * std::ceil(rows_kept / static_cast<double>(kStreamBlockRows)) * kDiskBytesPerChunk;
  // A streamed series' own B-tree node and the larger object header of a chunked dataset, for
  // each of the 27 streamed datasets (per-step, sysid, kernel), at the levels that stream.
  if (stage.record.level != RecordLevel::kSummary) disk += 27.0 * kDiskBytesPerStreamedDataset;

  // Kernel updates: one per epoch that can end in the stage, each with an H and a K block.
  const bool all_data = stage.learner.estimator == agent::Estimator::kAllData;
  const double columns = static_cast<double>(agent::feature_count(static_cast<Eigen::Index>(d))) +
                         (stage.learner.constant_feature || all_data ? 1.0 : 0.0);
  const double epoch = std::ceil(stage.learner.sample_factor * columns);
  if (stage.learner.learning) {
    // As agent::QLearner::max_updates.
    const double every = stage.learner.update_every;
    const double updates = all_data && every > 0 && steps >= epoch
                               ? 1 + std::floor((steps - epoch) / every)
                               : std::floor(steps / std::max(1.0, epoch));
    // The summary level keeps no per-update H and K.
    // Streamed: a block of updates in the record and the stream's row-major copy of it.
    const double per_update = 96.0 + 8.0 * (d * d + ma * nx) + 2 * kBlockOverhead;
    record += !stage.record.per_update_matrices() ? updates * 20.0
              : streamed ? block_of(updates, kStreamBlockUpdates) * 2 * per_update
                         : updates * per_update;
    // kernel/{t, status, condition, rank, gain_error, closed_loop_radius} and H, K; at the
    // summary level kernel/{t, status, gain_error}.
    disk += stage.record.per_update_matrices()
                ? updates * (40.0 + 8.0 * (d * d + ma * nx)) +
                      8.0 * std::ceil(updates / static_cast<double>(kStreamBlockUpdates)) * kDiskBytesPerChunk
                : updates * 20.0;
  }
  // Identification rows every record_every steps: [vec(A) vec(B) vec(F)] estimate and bound.
  const bool identifies = sherpa != nullptr || stage.sysid.enabled ||
                          stage.learner.algorithm == agent::Algorithm::kModelBased;
  double working = 0.0;
  if (identifies) {
    const double params = n * (n + m) + p * p;
    const double stride = stage.record.level == RecordLevel::kDecimated
                              ? static_cast<double>(stage.record.every)
                              : 1.0;
    const double rows =
        stage.record.level == RecordLevel::kSummary
            ? 0.0
            : std::floor(steps / (std::max(1, stage.sysid.record_every) * stride)) + 1;
    record += (streamed ? block_of(rows, kStreamBlockRows) : rows) * (16.0 * params + 16.0);
    disk += rows * (16.0 * params + 16.0) + 16.0 * params +  // and the final model
            4.0 * std::ceil(rows / static_cast<double>(kStreamBlockRows)) * kDiskBytesPerChunk;
    if (stage.sysid.options.window == sysid::Window::kSliding)
      working += 8.0 * static_cast<double>(stage.sysid.options.window_length) * (2 * n + m + 2 * p);
    working += 8.0 * 4 * (n + m + n + p) * (n + m + n + p);  // factors and sums
    if (stage.sysid.options.estimator == sysid::Estimator::kInstrumental) {
      // Lag-0 and lag-1 sums of [z; φ; y₊] (d = 3n + 3m with z = [y; u; e]) and the solve's
      // L × L, q × L factors.
      const double d = 3.0 * n + 3.0 * m;
      const double l = n + 2.0 * m;
      working += 8.0 * (2 * d * d + 6 * l * l + 6 * (n + m) * l);
    }
  }
  if (all_data) {
    // Statistics A1, A2 and b, the solved system, its QR, the null-space basis, and PI's
    // G and M (columns x features of X').
    const double fx = static_cast<double>(agent::feature_count(static_cast<Eigen::Index>(nx)));
    working += 8.0 * (5 * columns * columns + 3 * columns * fx + 10 * columns);
    // Least squares keeps R (N x N, N = columns + fx + 1, where the others keep A1 and A2), its
    // 32-row buffer and the affine sweep's columns x fx matrix.
    if (stage.learner.instrument == agent::Instrument::kNone)
      working += 8.0 * (fx * fx + 2 * columns * fx + 33 * (columns + fx + 1));
    if (stage.learner.instrument == agent::Instrument::kLagged2sls) {
      // 2SLS: q instruments; A1, A2, the system and its QR get q rows, plus Σψψᵀ and its factor.
      const double q = static_cast<double>(
                           agent::feature_count(static_cast<Eigen::Index>(nx + 2 * ma))) + 1.0;
      working += 8.0 * (3 * q * columns + q * fx + 3 * q * q + 6 * q);
    }
    // The instrumental variants' 32-row buffer of ψ and [φ; 1; φ_x; c] (ψ has at most the 2SLS
    // instruments' q entries; the just-identified ones have `columns`).
    if (stage.learner.instrument != agent::Instrument::kNone) {
      const double q = std::max(columns, static_cast<double>(agent::feature_count(
                                             static_cast<Eigen::Index>(nx + 2 * ma))) + 1.0);
      working += 8.0 * 32 * (q + columns + fx + 1);
    }
  } else {
    // The learner's epoch regressor Phi (rows x columns), its QR copy, and three row vectors.
    working += 8.0 * epoch * (2 * columns + 3);
  }
  return {to_bytes(record), to_bytes(working), to_bytes(disk)};
}

std::uint64_t estimate_run_disk(const RunSpec& spec) {
  std::uint64_t bytes = add(kDiskBytesPerFile, 2 * static_cast<std::uint64_t>(spec.resolved_yaml.size()));
  for (const StageSpec& s : spec.stages)
    bytes = add(bytes, add(kDiskBytesPerStage, estimate_stage_memory(s).disk));
  return bytes;
}

std::uint64_t estimate_run_memory_without_baseline(const RunSpec& spec, Storage storage) {
  if (storage == Storage::kStreamed) {
    // One stage's block and working set at a time (a finished stage's record keeps its final
    // matrices, kilobytes), and libhdf5's state for the file.
    std::uint64_t stage = 0;
    for (const StageSpec& s : spec.stages) {
      const StageMemory m = estimate_stage_memory(s, storage);
      stage = std::max(stage, add(m.record, m.working));
    }
    return add(add(stage, kStreamWriterBytes), (std::uint64_t{64} << 10) * spec.stages.size());
  }
  std::uint64_t records = 0, working = 0;
  for (const StageSpec& s : spec.stages) {
    const StageMemory m = estimate_stage_memory(s);
    records = add(records, m.record);
    working = std::max(working, m.working);
  }
  // While the last stage runs the earlier records are held; at the write the in-memory HDF5
  // image (lib/io/hdf5_writer.cpp: the core driver's buffer, grown by reallocation) and its copy
  // for write(2) as well. Measured peak at the write: 4.2-4.3 times the records (one_mass,
  // 2e5-6e6 steps); 5 leaves a margin.
  constexpr std::uint64_t kWriteFactor = 5;
  const std::uint64_t during = add(records, working);
  std::uint64_t at_write = 0;
  for (std::uint64_t i = 0; i < kWriteFactor; ++i) at_write = add(at_write, records);
  return std::max(during, at_write);
}

std::uint64_t estimate_run_memory(const RunSpec& spec, Storage storage) {
  return add(kBaselineBytes, estimate_run_memory_without_baseline(spec, storage));
}

std::string format_bytes(std::uint64_t bytes) {
  const double b = static_cast<double>(bytes);
  if (b >= 1024.0 * 1024 * 1024) return fmt::format("{:.2f} GiB", b / (1024.0 * 1024 * 1024));
  if (b >= 1024.0 * 1024) return fmt::format("{:.1f} MiB", b / (1024.0 * 1024));
  return fmt::format("{:.0f} KiB", std::ceil(b / 1024.0));
}

}  // namespace scl::experiment
