// Provenance and integrity of result files (issue 18): SHA-256 against FIPS 180-4 examples, the
// config digest read back, and data_sha256 catching a flipped data byte.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <string>

#include "common/sha256.hpp"
#include "io/hdf5_writer.hpp"

namespace fs = std::filesystem;
using scl::Sha256;

namespace {

scl::experiment::RunRecord small_record() {
  scl::experiment::RunRecord run;
  run.scl_version = "test";
  run.seed = 4;
  run.config_name = "c";
  run.config_yaml = "seed: 4\n";
  scl::experiment::StageRecord s;
  s.name = "s0";
  s.dt = 0.1;
  s.steps = 64;
  s.t = Eigen::VectorXd::LinSpaced(64, 0.0, 6.3);
  s.episode = Eigen::VectorXi::Zero(64);
  s.cost = Eigen::VectorXd::Constant(64, 2.0);
  s.x = scl::experiment::RowMatrix::Constant(64, 2, 0.25);
  run.stages.push_back(s);
  return run;
}

}  // namespace

TEST_CASE("SHA-256 matches the FIPS 180-4 examples", "[io]") {
  CHECK(Sha256::of("") == "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  CHECK(Sha256::of("abc") == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  CHECK(Sha256::of("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq") ==
        "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  Sha256 million;
  const std::string a(1000, 'a');
  for (int i = 0; i < 1000; ++i) million.update(a);
  CHECK(million.hex() == "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST_CASE("result files carry config_sha256 and a data digest that detects damage", "[io]") {
  const fs::path dir = fs::temp_directory_path() / ("scl-integrity-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string path = (dir / "r.h5").string();
  const auto run = small_record();
  scl::io::write_hdf5(run, path);
  const auto summary = scl::io::read_summary(path);
  CHECK(summary.config_sha256 == Sha256::of(run.config_yaml));
  CHECK(summary.data_sha256.size() == 64);
  CHECK(scl::io::verify_result(path).empty());

  // Flip one bit of the 0.25s of /stages/0/x (the only run of 128 such doubles in the file).
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  double quarter = 0.25;
  const std::string pattern(reinterpret_cast<const char*>(&quarter), sizeof quarter);
  const auto at = bytes.find(pattern + pattern + pattern + pattern);
  REQUIRE(at != std::string::npos);
  bytes[at + 8 * 40 + 3] ^= 0x01;
  const std::string damaged = (dir / "damaged.h5").string();
  std::ofstream(damaged, std::ios::binary) << bytes;
  CHECK(scl::io::read_summary(damaged).complete);  // the attributes are intact
  CHECK(scl::io::verify_result(damaged).find("data_sha256 mismatch") != std::string::npos);
  CHECK_FALSE(scl::io::verify_result((dir / "missing.h5").string()).empty());
  fs::remove_all(dir);
}
