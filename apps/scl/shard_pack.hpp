#pragma once
// `scl sweep --pack`: the sweep's result files gathered into one run pack per output directory
// (io::RunPack, "<name>-pack.h5").
//
// Each run is first written as its own result file, as without --pack (atomic: a kill -9 leaves
// only a temporary). Finished files are compressed and, in batches, moved into the pack: a new
// pack (the old one's runs and the batch) is written beside the old one and renamed over it, and
// only then are the batch's files removed. So at every instant each finished run is in the pack
// or in its own file (or, between the rename and the removal, both — the same bytes), and the
// pack is one some writer finished. A batch is written when it holds max(64, min(packed / 2,
// 1024)) runs or 256 MiB, and at the end of the sweep, also an interrupted one: up to 2048 runs
// each is copied about three times over the sweep, beyond that the pack is rewritten every 1024
// runs, and at most ~1024 runs wait as loose files.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "io/run_pack.hpp"

namespace scl::app {

class ShardPack {
 public:
  /// The pack of `config_name`'s runs in `dir`. With `resume`, an existing pack is opened and its
  /// damaged runs (sha256 mismatch) are reported and left out; without it, an existing pack's
  /// runs are kept unless this sweep adds the same seed (as single files of other seeds stay).
  /// @throws InputError when the existing file is not a run pack.
  ShardPack(const std::filesystem::path& dir, std::string config_name, std::string version, bool resume, bool quiet);

  static std::filesystem::path pack_path(const std::filesystem::path& dir, const std::string& config_name);

  /// Writes the packed run of `seed` to the temporary `out` for checking, if the pack holds an
  /// undamaged one; false if it holds none. @throws RunError when it cannot be read.
  bool extract(std::uint64_t seed, const std::string& out) const;

  /// Adds a finished result file of `seed`: compressed here (the calling thread), packed with
  /// the next batch, removed once the pack holding it is renamed into place. Thread-safe.
  /// @throws RunError when a batch cannot be written (the files stay; --resume packs them).
  void add(std::uint64_t seed, const std::filesystem::path& file);

  /// Writes what is left in the batch (at the end of the sweep). @throws RunError.
  void finish();

  std::size_t packed() const;

 private:
  void write_batch();  // holds mutex_

  std::filesystem::path dir_, path_;
  std::string config_name_, version_;
  bool quiet_{false};
  mutable std::mutex mutex_;
  std::unique_ptr<io::RunPack> pack_;  ///< the pack on disk (null: none yet)
  std::set<std::size_t> damaged_;      ///< entries of pack_ left out
  std::vector<io::PackedRun> batch_;
  std::vector<std::filesystem::path> batch_files_;
  std::uint64_t batch_bytes_{0};
};

}  // namespace scl::app
