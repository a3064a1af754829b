#pragma once

namespace scl {

/// Shell-style match of `s` against pattern `p` with '*' (any run) and '?' (any one character).
inline bool glob_match(const char* p, const char* s) {
  if (*p == '\0') return *s == '\0';
  if (*p == '*') return glob_match(p + 1, s) || (*s != '\0' && glob_match(p, s + 1));
  if (*s == '\0') return false;
  return (*p == '?' || *p == *s) && glob_match(p + 1, s + 1);
}

}  // namespace scl
