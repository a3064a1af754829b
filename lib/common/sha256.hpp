#pragma once
// SHA-256 (FIPS 180-4), header-only: the provenance (`config_sha256`) and integrity
// (`data_sha256`) digests of result files. Tested against the FIPS 180-4 examples, and the two
// compress paths against each other (tests/io/sha256_test.cpp).
//
// update() compresses whole 64-byte blocks straight from the caller's buffer and keeps only a
// partial block. The compress runs on the SHA extensions (SHA-NI) when the CPU has them (chosen
// at run time, scl::cpu_has_sha()), else on the portable scalar code; both compute the same
// FIPS 180-4 function, so the digests do not depend on the CPU.
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>

#include "common/cpu.hpp"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define SCL_SHA256_SHA_NI 1
#include <immintrin.h>
#else
#define SCL_SHA256_SHA_NI 0
#endif

namespace scl {

class Sha256 {
 public:
  /// Which compress an object uses: `automatic` takes SHA-NI when the CPU has it; `portable`
  /// forces the scalar code (tests compare the two).
  enum class Path { automatic, portable };

  Sha256() = default;
  explicit Sha256(Path path) : portable_(path == Path::portable) {}

  void update(const void* data, std::size_t size) {
    const auto* p = static_cast<const unsigned char*>(data);
    bits_ += static_cast<std::uint64_t>(size) * 8;
    if (fill_ > 0) {  // complete the buffered partial block first
      const std::size_t take = size < 64 - fill_ ? size : 64 - fill_;
      std::memcpy(block_.data() + fill_, p, take);
      fill_ += take;
      p += take;
      size -= take;
      if (fill_ < 64) return;
      compress(block_.data(), 1);
      fill_ = 0;
    }
    const std::size_t blocks = size / 64;
    if (blocks > 0) {
      compress(p, blocks);
      p += blocks * 64;
      size -= blocks * 64;
    }
    if (size > 0) {
      std::memcpy(block_.data(), p, size);
      fill_ = size;
    }
  }
  void update(const std::string& s) { update(s.data(), s.size()); }

  /// The digest as 64 lowercase hex digits; the object must not be updated afterwards.
  std::string hex() {
    const std::uint64_t bits = bits_;
    // Padding: 0x80, zeros up to 56 mod 64, the message length in bits (big-endian).
    block_[fill_++] = 0x80;
    if (fill_ > 56) {
      std::memset(block_.data() + fill_, 0, 64 - fill_);
      compress(block_.data(), 1);
      fill_ = 0;
    }
    std::memset(block_.data() + fill_, 0, 56 - fill_);
    for (int i = 0; i < 8; ++i)
      block_[56 + i] = static_cast<unsigned char>(bits >> (56 - 8 * i));
    compress(block_.data(), 1);
    fill_ = 0;
    static const char* kDigits = "0123456789abcdef";
    std::string out;
    out.reserve(64);
    for (std::uint32_t word : h_)
      for (int shift = 28; shift >= 0; shift -= 4) out += kDigits[(word >> shift) & 0xf];
    return out;
  }

  static std::string of(const std::string& s) {
    Sha256 h;
    h.update(s);
    return h.hex();
  }

  /// The FIPS 180-4 compress of `blocks` consecutive 64-byte blocks at `p` into the state `h`
  /// (H0..H7), scalar code for any CPU.
  static void compress_blocks_portable(std::uint32_t h[8], const unsigned char* p,
                                       std::size_t blocks) {
    for (; blocks > 0; --blocks, p += 64) {
      std::uint32_t w[64];
      for (int i = 0; i < 16; ++i)
        w[i] = (std::uint32_t{p[4 * i]} << 24) | (std::uint32_t{p[4 * i + 1]} << 16) |
               (std::uint32_t{p[4 * i + 2]} << 8) | std::uint32_t{p[4 * i + 3]};
      for (int i = 16; i < 64; ++i) {
        const std::uint32_t s0 = rotr(w[i - 15], 7) ^ rotr(w[i - 15], 18) ^ (w[i - 15] >> 3);
        const std::uint32_t s1 = rotr(w[i - 2], 17) ^ rotr(w[i - 2], 19) ^ (w[i - 2] >> 10);
        w[i] = w[i - 16] + s0 + w[i - 7] + s1;
      }
      std::uint32_t a = h[0], b = h[1], c = h[2], d = h[3], e = h[4], f = h[5], g = h[6],
                    hh = h[7];
      for (int i = 0; i < 64; ++i) {
        const std::uint32_t t1 = hh + (rotr(e, 6) ^ rotr(e, 11) ^ rotr(e, 25)) +
                                 ((e & f) ^ (~e & g)) + kK[i] + w[i];
        const std::uint32_t t2 =
            (rotr(a, 2) ^ rotr(a, 13) ^ rotr(a, 22)) + ((a & b) ^ (a & c) ^ (b & c));
        hh = g;
        g = f;
        f = e;
        e = d + t1;
        d = c;
        c = b;
        b = a;
        a = t1 + t2;
      }
      h[0] += a;
      h[1] += b;
      h[2] += c;
      h[3] += d;
      h[4] += e;
      h[5] += f;
      h[6] += g;
      h[7] += hh;
    }
  }

#if SCL_SHA256_SHA_NI
  /// The same compress on the SHA extensions; only call it when scl::cpu_has_sha().
  ///
  /// The state lives in two registers the way sha256rnds2 wants it, lanes high to low:
  /// abef = (A, B, E, F) and cdgh = (C, D, G, H). One sha256rnds2(cdgh, abef, wk) does two
  /// rounds with W[t] + K[t] from the low two lanes of wk and returns the new (A, B, E, F); the
  /// old abef is then the new (C, D, G, H), so four rounds are two calls with the roles swapped.
  /// The schedule keeps W in groups of four, g[n] = W[4n .. 4n+3] (lane j = W[4n+j]); for n >= 4
  ///   sha256msg1(g[n-4], g[n-3])   lane j: W[4n-16+j] + sigma0(W[4n-15+j])
  ///   + alignr(g[n-1], g[n-2], 4)  lane j: W[4n-7+j]
  ///   sha256msg2(that, g[n-1])     adds sigma1(W[4n+j-2]), W[4n+j-2] taken from g[n-1] for
  ///                                j < 2 and from its own lanes 0, 1 for j >= 2,
  /// which is W[t] = sigma1(W[t-2]) + W[t-7] + sigma0(W[t-15]) + W[t-16].
  __attribute__((target("sha,sse4.1,ssse3"))) static void compress_blocks_sha_ni(
      std::uint32_t h[8], const unsigned char* p, std::size_t blocks) {
    // Byte order: each 32-bit lane of a loaded block is big-endian in memory.
    const __m128i bswap = _mm_set_epi8(12, 13, 14, 15, 8, 9, 10, 11, 4, 5, 6, 7, 0, 1, 2, 3);
    __m128i abef = _mm_set_epi32(static_cast<int>(h[0]), static_cast<int>(h[1]),
                                 static_cast<int>(h[4]), static_cast<int>(h[5]));
    __m128i cdgh = _mm_set_epi32(static_cast<int>(h[2]), static_cast<int>(h[3]),
                                 static_cast<int>(h[6]), static_cast<int>(h[7]));
    for (; blocks > 0; --blocks, p += 64) {
      const __m128i abef_in = abef;
      const __m128i cdgh_in = cdgh;
      __m128i g[4];
      for (int n = 0; n < 4; ++n)
        g[n] = _mm_shuffle_epi8(
            _mm_loadu_si128(reinterpret_cast<const __m128i*>(p + 16 * n)), bswap);
#pragma GCC unroll 16
      for (int n = 0; n < 16; ++n) {
        if (n >= 4) {  // g[n % 4] holds g[n-4] and becomes g[n]
          const __m128i prev1 = g[(n + 3) % 4];  // g[n-1]
          const __m128i prev2 = g[(n + 2) % 4];  // g[n-2]
          const __m128i partial =
              _mm_add_epi32(_mm_sha256msg1_epu32(g[n % 4], g[(n + 1) % 4]),
                            _mm_alignr_epi8(prev1, prev2, 4));
          g[n % 4] = _mm_sha256msg2_epu32(partial, prev1);
        }
        __m128i wk = _mm_add_epi32(
            g[n % 4], _mm_loadu_si128(reinterpret_cast<const __m128i*>(kK + 4 * n)));
        cdgh = _mm_sha256rnds2_epu32(cdgh, abef, wk);  // rounds 4n, 4n+1: cdgh <- new abef
        wk = _mm_shuffle_epi32(wk, 0x0e);              // lanes 2, 3 down to 0, 1
        abef = _mm_sha256rnds2_epu32(abef, cdgh, wk);  // rounds 4n+2, 4n+3: roles back
      }
      abef = _mm_add_epi32(abef, abef_in);
      cdgh = _mm_add_epi32(cdgh, cdgh_in);
    }
    alignas(16) std::uint32_t out_abef[4];
    alignas(16) std::uint32_t out_cdgh[4];
    _mm_store_si128(reinterpret_cast<__m128i*>(out_abef), abef);
    _mm_store_si128(reinterpret_cast<__m128i*>(out_cdgh), cdgh);
    // Lanes low to high: F, E, B, A and H, G, D, C.
    h[0] = out_abef[3];
    h[1] = out_abef[2];
    h[4] = out_abef[1];
    h[5] = out_abef[0];
    h[2] = out_cdgh[3];
    h[3] = out_cdgh[2];
    h[6] = out_cdgh[1];
    h[7] = out_cdgh[0];
  }
#endif

 private:
  static std::uint32_t rotr(std::uint32_t x, int n) { return (x >> n) | (x << (32 - n)); }

  void compress(const unsigned char* p, std::size_t blocks) {
#if SCL_SHA256_SHA_NI
    if (!portable_ && cpu_has_sha()) {
      compress_blocks_sha_ni(h_.data(), p, blocks);
      return;
    }
#endif
    compress_blocks_portable(h_.data(), p, blocks);
  }

  static constexpr std::uint32_t kK[64] = {
      0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4,
      0xab1c5ed5, 0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe,
      0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f,
      0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7,
      0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc,
      0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b,
      0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116,
      0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
      0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7,
      0xc67178f2};

  std::array<std::uint32_t, 8> h_{0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a,
                                  0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
  std::array<unsigned char, 64> block_{};
  std::size_t fill_{0};
  std::uint64_t bits_{0};
  bool portable_{false};
};

}  // namespace scl
