#pragma once
// A run pack: the result files of a sweep shard in one HDF5 file (`scl sweep --pack`).
//
// Each run's result file (exactly the bytes `scl sweep` writes without --pack) is stored
// zlib-compressed in one byte dataset, with an index of one row per run. A pack is never changed
// in place: every write builds a new pack (the runs kept from the old one and the new ones) in a
// temporary, reserved, fsync'd and renamed over the old one, so a pack on disk is always one a
// writer finished — a kill -9 at any point leaves the old pack or the new one, never a half.
//
// Layout (docs/results.md, "Run packs"). Root attributes: `scl_pack` (int, the format version,
// 1), `scl_version`, `config_name`, `runs` (int64, the index length), `compression` ("zlib").
// Datasets, one row per run, sorted by seed: `seed` (uint64), `offset`, `size` (uint64: the
// run's compressed bytes in `images`), `image_size` (uint64: the result file's bytes), `sha256`
// (64-character strings: SHA-256 of the compressed bytes, checked before any use); `images`
// (uint8, contiguous: the compressed result files back to back).
#include <cstdint>
#include <string>
#include <vector>

namespace scl::io {

/// One run of a pack (a row of its index).
struct PackEntry {
  std::uint64_t seed{0};
  std::uint64_t offset{0};      ///< first byte in `images`
  std::uint64_t size{0};        ///< compressed bytes
  std::uint64_t image_size{0};  ///< the result file's bytes
  std::string sha256;           ///< of the compressed bytes, 64 hex digits
};

/// A run ready to go into a pack: the result file's bytes, compressed.
struct PackedRun {
  std::uint64_t seed{0};
  std::vector<unsigned char> stored;  ///< zlib stream of the result file
  std::uint64_t image_size{0};
  std::string sha256;  ///< of `stored`
};

/// Compresses a result file's bytes for a pack (zlib level 6). @throws RunError.
PackedRun pack_image(std::uint64_t seed, const std::vector<unsigned char>& image);

/// Reads a result file and compresses it for a pack. @throws RunError "<path>: cannot read ...".
PackedRun pack_file(std::uint64_t seed, const std::string& path);

/// Writes a result file's bytes (RunPack::image) to `path` atomically (temporary + rename).
/// @throws RunError "<path>: cannot write result: ...".
void write_result_image(const std::string& path, const std::vector<unsigned char>& image);

/// True if `path` is a readable HDF5 file with the root attribute `scl_pack`. Never throws.
bool is_pack(const std::string& path);

/// A pack opened for reading: its index is read at construction. Thread-safe for reads (lib/io's
/// mutex is taken per call).
class RunPack {
 public:
  /// @throws RunError "<path>: not an scl run pack: <reason>" (not HDF5, no `scl_pack`, a newer
  ///   format, an index whose columns disagree or whose rows overlap or leave `images`).
  explicit RunPack(std::string path);

  const std::string& path() const { return path_; }
  const std::string& config_name() const { return config_name_; }
  const std::vector<PackEntry>& entries() const { return entries_; }
  /// The entry of `seed`, or nullptr.
  const PackEntry* find(std::uint64_t seed) const;

  /// For every entry, "" if its stored bytes match its sha256, else why (reads `images` once, in
  /// blocks of a few MiB). Never throws for a damaged pack (a read error is every entry's why).
  std::vector<std::string> verify() const;

  /// The entry's compressed bytes, checked against its sha256. @throws RunError on a mismatch.
  PackedRun stored(const PackEntry& entry) const;

  /// The entry's result file, decompressed and checked (sha256 of the stored bytes, image_size).
  /// @throws RunError "<path>: seed N: <reason>".
  std::vector<unsigned char> image(const PackEntry& entry) const;

 private:
  std::string path_;
  std::string config_name_;
  std::vector<PackEntry> entries_;
};

/// Writes a pack at `path`: the entries `keep` of `old` (indices into old->entries(); `old` may be
/// null with `keep` empty) and the runs `added`, sorted by seed; a seed may appear once. Built in
/// "<path>.tmp.<pid>" (its size reserved with fallocate first, so a full disk is a clean error
/// before libhdf5 writes), fsync'd and renamed over `path`; on any error the temporary is removed
/// and `path` is unchanged. @throws RunError "<path>: cannot write run pack: <reason>".
void write_pack(const std::string& path, const std::string& config_name, const std::string& version,
                const RunPack* old, const std::vector<std::size_t>& keep, const std::vector<PackedRun>& added);

}  // namespace scl::io
