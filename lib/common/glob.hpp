#pragma once

namespace scl {

/// Shell-style match of `s` against pattern `p` with '*' (any run) and '?' (any one character).
/// Iterative, retrying only from the last '*': O(|p| |s|), where the recursive form took
/// exponential time on patterns like "*a*a*a...*b" (fuzz/: a 274-byte config hung scl validate).
inline bool glob_match(const char* p, const char* s) {
  const char* star = nullptr;  // the last '*' seen, and where its match may be extended from
  const char* retry = nullptr;
  while (*s != '\0') {
    if (*p == '*') {
      star = p++;
      retry = s;
    } else if (*p != '\0' && (*p == '?' || *p == *s)) {
      ++p;
      ++s;
    } else if (star != nullptr) {
      p = star + 1;
      s = ++retry;
    } else {
      return false;
    }
  }
  while (*p == '*') ++p;
  return *p == '\0';
}

}  // namespace scl
