// Run packs (scl sweep --pack): result files stored compressed in one HDF5 file, read back byte
// for byte; damage found by the index's sha256; a failed write leaves the old pack.
#include <sys/stat.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "common/error.hpp"
#include "io/hdf5_writer.hpp"
#include "io/run_pack.hpp"

namespace fs = std::filesystem;
using scl::io::PackedRun;
using scl::io::RunPack;

namespace {

fs::path temp_dir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("scl-pack-" + std::to_string(getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

/// `size` bytes, half compressible (runs of one byte) and half random, like a result file.
std::vector<unsigned char> image_of(std::size_t size, unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<unsigned char> v(size);
  for (std::size_t i = 0; i < size; ++i) v[i] = i % 64 < 32 ? static_cast<unsigned char>(i / 64) : rng() & 0xff;
  return v;
}

std::vector<unsigned char> bytes_of(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::vector<unsigned char>(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

TEST_CASE("a run pack gives back every stored file byte for byte, sorted by seed", "[io][pack]") {
  const auto dir = temp_dir("roundtrip");
  const std::string path = (dir / "c-pack.h5").string();
  std::vector<std::vector<unsigned char>> images;
  std::vector<PackedRun> runs;
  const std::uint64_t seeds[] = {9, 2, 5, 100, 7};
  for (int i = 0; i < 5; ++i) {
    images.push_back(image_of(1000 + 3777 * static_cast<std::size_t>(i), static_cast<unsigned>(i)));
    runs.push_back(scl::io::pack_image(seeds[i], images.back()));
    CHECK(runs.back().stored.size() < images.back().size());  // compressed
  }
  scl::io::write_pack(path, "c", "test", nullptr, {}, runs);
  CHECK(scl::io::is_pack(path));
  RunPack pack(path);
  CHECK(pack.config_name() == "c");
  REQUIRE(pack.entries().size() == 5);
  for (std::size_t i = 1; i < 5; ++i) CHECK(pack.entries()[i - 1].seed < pack.entries()[i].seed);
  for (int i = 0; i < 5; ++i) {
    const auto* e = pack.find(seeds[i]);
    REQUIRE(e != nullptr);
    CHECK(pack.image(*e) == images[static_cast<std::size_t>(i)]);
  }
  CHECK(pack.find(3) == nullptr);
  for (const auto& why : pack.verify()) CHECK(why.empty());
  // No temporary is left beside it.
  for (const auto& f : fs::directory_iterator(dir)) CHECK(f.path().filename() == "c-pack.h5");

  SECTION("a new pack keeps some runs of the old one and adds others") {
    const auto extra = image_of(5000, 42);
    const std::vector<std::size_t> keep = {0, 2, 4};  // seeds 2, 7, 100
    RunPack old(path);
    scl::io::write_pack(path, "c", "test", &old, keep, {scl::io::pack_image(3, extra)});
    RunPack again(path);
    REQUIRE(again.entries().size() == 4);
    CHECK(again.find(5) == nullptr);
    CHECK(again.image(*again.find(3)) == extra);
    CHECK(again.image(*again.find(100)) == images[3]);
    CHECK(again.image(*again.find(2)) == images[1]);
  }
  SECTION("a flipped byte is found by verify() and refused by image()") {
    const auto* last = &pack.entries().back();
    {
      std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
      // `images` is contiguous and last: the last run's stored bytes end near the file's end.
      f.seekg(-10, std::ios::end);
      char c = 0;
      f.get(c);
      f.seekp(-10, std::ios::end);
      f.put(static_cast<char>(c ^ 1));
    }
    RunPack damaged(path);
    const auto why = damaged.verify();
    int bad = 0;
    for (const auto& w : why) bad += w.empty() ? 0 : 1;
    CHECK(bad == 1);
    CHECK(why.back().find("sha256 mismatch") != std::string::npos);
    CHECK_THROWS_AS(damaged.image(damaged.entries().back()), scl::RunError);
    CHECK(damaged.image(damaged.entries().front()) == images[1]);
    // Copying a damaged run into a new pack is refused, and the old pack stays.
    const auto before = bytes_of(path);
    std::vector<std::size_t> all = {0, 1, 2, 3, 4};
    CHECK_THROWS_AS(scl::io::write_pack(path, "c", "test", &damaged, all, {}), scl::RunError);
    CHECK(bytes_of(path) == before);
    (void)last;
  }
}

TEST_CASE("a failed pack write leaves the old pack and no temporary", "[io][pack]") {
  const auto dir = temp_dir("fail");
  const std::string path = (dir / "c-pack.h5").string();
  scl::io::write_pack(path, "c", "test", nullptr, {}, {scl::io::pack_image(1, image_of(3000, 1))});
  const auto before = bytes_of(path);
  // A seed twice: refused before anything is written.
  const auto twice = scl::io::pack_image(1, image_of(10, 2));
  RunPack old(path);
  CHECK_THROWS_WITH(scl::io::write_pack(path, "c", "test", &old, {0}, {twice}),
                    Catch::Contains("cannot write run pack") && Catch::Contains("seed 1 twice"));
  // A directory that cannot be written (not as root: root writes anyway).
  if (geteuid() != 0) {
    fs::permissions(dir, fs::perms::owner_read | fs::perms::owner_exec);
    CHECK_THROWS_AS(scl::io::write_pack(path, "c", "test", nullptr, {}, {twice}), scl::RunError);
    fs::permissions(dir, fs::perms::owner_all);
  }
  CHECK(bytes_of(path) == before);
  for (const auto& f : fs::directory_iterator(dir)) CHECK(f.path().filename() == "c-pack.h5");
}

TEST_CASE("an empty pack and files that are not packs", "[io][pack]") {
  const auto dir = temp_dir("edge");
  const std::string path = (dir / "e-pack.h5").string();
  scl::io::write_pack(path, "e", "test", nullptr, {}, {});
  RunPack pack(path);
  CHECK(pack.entries().empty());
  CHECK(pack.verify().empty());
  // A result file is not a pack; nor is a text file.
  scl::experiment::RunRecord run;
  run.scl_version = "test";
  run.config_name = "e";
  scl::io::write_hdf5(run, (dir / "r.h5").string());
  CHECK_FALSE(scl::io::is_pack((dir / "r.h5").string()));
  CHECK_THROWS_WITH(RunPack((dir / "r.h5").string()), Catch::Contains("not an scl run pack"));
  std::ofstream(dir / "t.h5") << "not hdf5";
  CHECK_FALSE(scl::io::is_pack((dir / "t.h5").string()));
  CHECK_THROWS_WITH(RunPack((dir / "t.h5").string()), Catch::Contains("not an scl run pack"));
}
