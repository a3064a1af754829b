#pragma once
// An upper estimate of a run's peak memory, computed from the resolved config before any work,
// so that a run that cannot fit is refused up front instead of dying (or losing its result) late.
#include <cstdint>
#include <string>

#include "experiment/spec.hpp"

namespace scl::experiment {

/// Where a run's growing series live: kept in the records to the end and written at once
/// (io::write_hdf5), or streamed to the file in blocks (io::ResultStream, as scl run and sweep do).
enum class Storage : std::int8_t { kInMemory, kStreamed };

/// The parts of a stage's estimate, in bytes.
struct StageMemory {
  /// The StageRecord's buffers: kept until the run is written (kInMemory), or one block of the
  /// streamed series and the stream's staging copy of a block of updates (kStreamed).
  std::uint64_t record{0};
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
StageMemory estimate_stage_memory(const StageSpec& stage, Storage storage = Storage::kInMemory);

/// Fixed cost of the process (code, libraries, heap arenas), measured: ~25 MiB here.
inline constexpr std::uint64_t kBaselineBytes = std::uint64_t{64} << 20;

/// libhdf5's state for one streamed file: its metadata cache (at most 32 MiB by default, grown
/// with the chunk indexes) and the deflate buffers of a chunk.
inline constexpr std::uint64_t kStreamWriterBytes = std::uint64_t{40} << 20;

/// Peak bytes of one run in its own process: the baseline, then
///  - kInMemory: the larger of (every stage's record + the largest working set) and the write
///    (5 x the records: the records, the in-memory HDF5 image as the core driver grows it, and
///    its copy; measured 4.2-4.3 x);
///  - kStreamed: the largest (block record + working set) of a stage and kStreamWriterBytes,
///    independent of the stages' length but for the summary level's update history.
std::uint64_t estimate_run_memory(const RunSpec& spec, Storage storage = Storage::kInMemory);

/// Peak bytes of a run without the baseline, for `jobs` runs sharing one process.
std::uint64_t estimate_run_memory_without_baseline(const RunSpec& spec,
                                                   Storage storage = Storage::kInMemory);

/// Metadata of a result file besides the datasets (groups, attributes, B-trees, the heap), per
/// stage and per file; measured 18-25 KiB per stage (msd/one_mass, msd/safe_curriculum,
/// quadrotor/safe_curriculum_vi at the summary level).
inline constexpr std::uint64_t kDiskBytesPerStage = std::uint64_t{32} << 10;
inline constexpr std::uint64_t kDiskBytesPerFile = std::uint64_t{16} << 10;
/// A streamed (chunked) series' index per chunk: its B-tree entry and node share, with room.
inline constexpr std::uint64_t kDiskBytesPerChunk = 256;
/// A streamed series' fixed share: its chunk B-tree's first node and the chunked layout and
/// filter messages (measured: the quadrotor configs' files were 0.3 % above the estimate without).
inline constexpr std::uint64_t kDiskBytesPerStreamedDataset = 1024;

/// An upper estimate of the bytes of `spec`'s result file at its stages' record levels: every
/// StageMemory::disk, the resolved config (twice: the attribute and its digest context) and
/// kDiskBytesPerStage per stage and kDiskBytesPerFile. It bounds streamed files too (their
/// chunk indexes are in StageMemory::disk; compression only shrinks), which ResultStream reserves.
std::uint64_t estimate_run_disk(const RunSpec& spec);

/// "1.23 GiB", "512 MiB", "900 KiB".
std::string format_bytes(std::uint64_t bytes);

}  // namespace scl::experiment
