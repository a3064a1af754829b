#include "shard_pack.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <fstream>

#include "common.hpp"
#include "common/error.hpp"

namespace scl::app {

namespace {

constexpr std::size_t kMinBatch = 64;
/// At most this many runs wait as loose files (a cluster's inode quota counts them).
constexpr std::size_t kMaxBatch = 1024;
constexpr std::uint64_t kMaxBatchBytes = std::uint64_t{256} << 20;

}  // namespace

std::filesystem::path ShardPack::pack_path(const std::filesystem::path& dir, const std::string& config_name) {
  return dir / fmt::format("{}-pack.h5", config_name);
}

ShardPack::ShardPack(const std::filesystem::path& dir, std::string config_name, std::string version, bool resume,
                     bool quiet)
    : dir_(dir), path_(pack_path(dir, config_name)), config_name_(std::move(config_name)),
      version_(std::move(version)), quiet_(quiet) {
  std::error_code ec;
  if (!std::filesystem::exists(path_, ec)) return;
  if (!io::is_pack(path_.string()))
    throw InputError(fmt::format("{}: exists and is not an scl run pack; refusing to replace it (choose another --out)",
                                 path_.string()));
  try {
    pack_ = std::make_unique<io::RunPack>(path_.string());
  } catch (const RunError& e) {
    throw InputError(std::string(e.what()) + " (move it away to start the pack afresh)");
  }
  if (pack_->config_name() != config_name_)
    throw InputError(fmt::format("{}: a run pack of '{}', not of '{}'; refusing to mix them (choose another --out)",
                                 path_.string(), pack_->config_name(), config_name_));
  if (!resume) return;
  const std::vector<std::string> why = pack_->verify();
  for (std::size_t i = 0; i < why.size(); ++i)
    if (!why[i].empty()) {
      damaged_.insert(i);
      if (!quiet_) eprint("scl sweep: {}: {}; left out of the pack (rerun)\n", path_.string(), why[i]);
    }
}

bool ShardPack::extract(std::uint64_t seed, const std::string& out) const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!pack_) return false;
  const io::PackEntry* e = pack_->find(seed);
  if (e == nullptr || damaged_.count(static_cast<std::size_t>(e - pack_->entries().data())) > 0) return false;
  const std::vector<unsigned char> image = pack_->image(*e);
  // Straight to `out` (itself a temporary, "<name>.h5.tmp.<pid>", which --resume removes if a
  // kill -9 leaves it): no second temporary that a kill could leave under another name.
  std::ofstream f(out, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(image.data()), static_cast<std::streamsize>(image.size()));
  f.close();
  if (!f) throw RunError(out + ": cannot write the unpacked run");
  return true;
}

void ShardPack::add(std::uint64_t seed, const std::filesystem::path& file) {
  io::PackedRun run = io::pack_file(seed, file.string());  // outside the lock: the other workers go on
  std::lock_guard<std::mutex> lock(mutex_);
  batch_bytes_ += run.stored.size();
  batch_.push_back(std::move(run));
  batch_files_.push_back(file);
  const std::size_t packed = pack_ ? pack_->entries().size() : 0;
  if (batch_.size() >= std::max(kMinBatch, std::min(packed / 2, kMaxBatch)) || batch_bytes_ >= kMaxBatchBytes)
    write_batch();
}

void ShardPack::finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!batch_.empty()) write_batch();
}

std::size_t ShardPack::packed() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return pack_ ? pack_->entries().size() : 0;
}

void ShardPack::write_batch() {
  // Kept: the pack's runs but the damaged ones and those the batch replaces.
  std::vector<std::size_t> keep;
  if (pack_) {
    std::set<std::uint64_t> fresh;
    for (const auto& r : batch_) fresh.insert(r.seed);
    for (std::size_t i = 0; i < pack_->entries().size(); ++i)
      if (damaged_.count(i) == 0 && fresh.count(pack_->entries()[i].seed) == 0) keep.push_back(i);
  }
  // A seed twice in one batch (a file re-added): the later one wins.
  std::set<std::uint64_t> seen;
  std::vector<io::PackedRun> unique;
  for (auto it = batch_.rbegin(); it != batch_.rend(); ++it)
    if (seen.insert(it->seed).second) unique.push_back(std::move(*it));
  batch_ = std::move(unique);
  io::write_pack(path_.string(), config_name_, version_, pack_.get(), keep, batch_);
  pack_ = std::make_unique<io::RunPack>(path_.string());
  damaged_.clear();
  // Only now, with the pack holding them renamed into place, are the files removed.
  for (const auto& f : batch_files_) {
    std::error_code ec;
    std::filesystem::remove(f, ec);
  }
  batch_.clear();
  batch_files_.clear();
  batch_bytes_ = 0;
}

}  // namespace scl::app
