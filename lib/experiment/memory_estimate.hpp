#pragma once
// An upper estimate of a run's peak memory, computed from the resolved config before any work,
// so that a run that cannot fit is refused up front instead of dying (or losing its result) late.
#include <cstdint>
#include <string>

#include "experiment/spec.hpp"

namespace scl::experiment {

/// The parts of a stage's estimate, in bytes.
struct StageMemory {
  std::uint64_t record{0};   ///< the StageRecord's buffers, kept until the run is written
  std::uint64_t working{0};  ///< live during the stage only: the learner's regressor, its QR
                             ///< and the identifier's window
  std::uint64_t disk{0};     ///< the stage's datasets in the result file, uncompressed
};

/// Bytes the stage runner allocates for `stage`: per kept step (stage.record: all, every N-th
/// or none) t, episode, x, x_meas, r, u, u_agent, cost, the safety series and the SSS; one kernel
/// update (d² + m_a(n+p) numbers; 20 bytes at the summary level) per epoch; one
/// identification row (2 P + 2 numbers) per kept `record_every` steps; the learner's epoch
/// regressor (rows × columns, twice: the matrix and its QR) and a sliding identification window.
/// @throws std::invalid_argument for a stage the config validation should have rejected.
StageMemory estimate_stage_memory(const StageSpec& stage);

/// Fixed cost of the process (code, libraries, heap arenas), measured: ~25 MiB here.
inline constexpr std::uint64_t kBaselineBytes = std::uint64_t{64} << 20;

/// Peak bytes of one run in its own process: the baseline, then the larger of (every stage's
/// record + the largest working set) and the write (5 x the records: the records, the in-memory
/// HDF5 image as the core driver grows it, and its copy; measured 4.2-4.3 x).
std::uint64_t estimate_run_memory(const RunSpec& spec);

/// Peak bytes of a run without the baseline, for `jobs` runs sharing one process.
std::uint64_t estimate_run_memory_without_baseline(const RunSpec& spec);

/// Metadata of a result file besides the datasets (groups, attributes, B-trees, the heap), per
/// stage and per file; measured 18-25 KiB per stage (msd/one_mass, msd/safe_curriculum,
/// quadrotor/safe_curriculum_vi at the summary level).
inline constexpr std::uint64_t kDiskBytesPerStage = std::uint64_t{32} << 10;
inline constexpr std::uint64_t kDiskBytesPerFile = std::uint64_t{16} << 10;

/// An upper estimate of the bytes of `spec`'s result file at its stages' record levels: every
/// StageMemory::disk, the resolved config (twice: the attribute and its digest context) and
/// kDiskBytesPerStage per stage and kDiskBytesPerFile.
std::uint64_t estimate_run_disk(const RunSpec& spec);

/// "1.23 GiB", "512 MiB", "900 KiB".
std::string format_bytes(std::uint64_t bytes);

}  // namespace scl::experiment
