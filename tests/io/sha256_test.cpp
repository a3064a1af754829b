// common/sha256.hpp: the FIPS 180-4 examples on both compress paths, and the SHA-NI path against
// the portable one on random inputs fed in random pieces (whole blocks straight from the input,
// partial blocks buffered).
#include <algorithm>
#include <catch2/catch.hpp>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "common/cpu.hpp"
#include "common/sha256.hpp"

using scl::Sha256;

namespace {

std::string digest(Sha256::Path path, const std::string& s) {
  Sha256 h(path);
  h.update(s);
  return h.hex();
}

}  // namespace

TEST_CASE("SHA-256 gives the FIPS 180-4 digests on the portable and the automatic path", "[io]") {
  for (const auto path : {Sha256::Path::portable, Sha256::Path::automatic}) {
    CAPTURE(path == Sha256::Path::portable);
    CHECK(digest(path, "") == "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
    CHECK(digest(path, "abc") ==
          "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    CHECK(digest(path, "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq") ==
          "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
    // One million 'a', in one piece and in pieces of 1000.
    const std::string million(1000000, 'a');
    CHECK(digest(path, million) ==
          "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
    Sha256 pieces(path);
    for (int i = 0; i < 1000; ++i) pieces.update(million.data(), 1000);
    CHECK(pieces.hex() == "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  }
}

TEST_CASE("SHA-256 digests do not depend on how the input is split", "[io]") {
  std::mt19937_64 rng(26);
  for (int trial = 0; trial < 200; ++trial) {
    const std::size_t size = std::uniform_int_distribution<std::size_t>(0, 3000)(rng);
    std::vector<unsigned char> data(size);
    for (auto& b : data) b = static_cast<unsigned char>(rng());
    Sha256 whole(Sha256::Path::portable);
    whole.update(data.data(), data.size());
    const std::string expected = whole.hex();
    for (const auto path : {Sha256::Path::portable, Sha256::Path::automatic}) {
      Sha256 split(path);
      std::size_t at = 0;
      while (at < size) {
        // Pieces of 0 to 200 bytes: empty updates, partial blocks, several whole blocks.
        const std::size_t take =
            std::min(size - at, std::uniform_int_distribution<std::size_t>(0, 200)(rng));
        split.update(data.data() + at, take);
        at += take;
      }
      CAPTURE(trial, size, path == Sha256::Path::portable);
      CHECK(split.hex() == expected);
    }
  }
}

TEST_CASE("SHA-256: the SHA-NI compress equals the portable one bitwise", "[io]") {
#if SCL_SHA256_SHA_NI
  if (!scl::cpu_has_sha()) {
    WARN("this CPU has no SHA extensions: only the portable compress is tested");
    return;
  }
  std::mt19937_64 rng(180);
  for (int trial = 0; trial < 500; ++trial) {
    const std::size_t blocks = std::uniform_int_distribution<std::size_t>(1, 40)(rng);
    std::vector<unsigned char> data(64 * blocks);
    for (auto& b : data) b = static_cast<unsigned char>(rng());
    std::uint32_t portable[8];
    for (auto& w : portable) w = static_cast<std::uint32_t>(rng());  // any state, not only H(0)
    std::uint32_t sha_ni[8];
    std::copy(portable, portable + 8, sha_ni);
    Sha256::compress_blocks_portable(portable, data.data(), blocks);
    Sha256::compress_blocks_sha_ni(sha_ni, data.data(), blocks);
    CAPTURE(trial, blocks);
    CHECK(std::equal(portable, portable + 8, sha_ni));
  }
  // And whole digests of random lengths, the automatic path (SHA-NI here) against the portable.
  for (int trial = 0; trial < 100; ++trial) {
    const std::size_t size = std::uniform_int_distribution<std::size_t>(0, 70000)(rng);
    std::string s(size, '\0');
    for (auto& c : s) c = static_cast<char>(rng());
    CAPTURE(trial, size);
    CHECK(digest(Sha256::Path::automatic, s) == digest(Sha256::Path::portable, s));
  }
#else
  WARN("no SHA-NI build on this compiler/architecture: only the portable compress is tested");
#endif
}
