#pragma once
// Running the scl binary (SCL_BINARY) from the CLI tests: captured output and exit code, or a
// forked child with its stderr in a file.
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace scl_test {

struct Result {
  int code;
  std::string output;  ///< stdout and stderr
};

/// Output of a shell command line (stdout and whatever it redirects there) and its exit code.
inline Result capture(const std::string& cmd) {
  FILE* pipe = popen(cmd.c_str(), "r");
  REQUIRE(pipe != nullptr);
  std::string out;
  char buf[4096];
  while (std::size_t n = fread(buf, 1, sizeof buf, pipe)) out.append(buf, n);
  const int status = pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

/// `scl ARGS` (stdout and stderr).
inline Result run(const std::string& args) {
  return capture(std::string(SCL_BINARY) + " " + args + " 2>&1");
}

inline int shell(const std::string& cmd) {
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

/// Forks scl with `args`, stderr to `log` (opened with `mode`); `child` runs in the child before
/// exec (e.g. setrlimit). Returns the child's pid.
inline pid_t start_scl(const std::vector<std::string>& args, const std::filesystem::path& log,
                       const char* mode, const std::function<void()>& child = {}) {
  const pid_t pid = fork();
  REQUIRE(pid >= 0);
  if (pid == 0) {
    FILE* f = std::freopen(log.c_str(), mode, stderr);
    (void)f;
    if (child) child();
    std::vector<char*> argv;
    std::string bin = SCL_BINARY;
    argv.push_back(bin.data());
    std::vector<std::string> copy = args;
    for (auto& a : copy) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(bin.c_str(), argv.data());
    _exit(127);
  }
  return pid;
}

}  // namespace scl_test
