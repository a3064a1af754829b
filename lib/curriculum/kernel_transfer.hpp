#pragma once
// Semantic kernel transfer between curricular stages (thesis §III.B, §8.3; SPEC §7): the new
// kernel starts from identity (or zero) and copies every entry of the previous kernel whose row
// and column signals, by name, exist in both stages — whatever changed in between (masses
// inserted, inputs handed over, references added).
#include <Eigen/Dense>
#include <string>
#include <vector>

namespace scl::curriculum {

struct TransferResult {
  Eigen::MatrixXd H;
  /// For each signal of the new kernel, its index in the previous kernel or -1 (new signal).
  std::vector<int> source_index;
  std::int64_t copied_entries{0};
  std::vector<std::string> carried;  ///< names present in both kernels
  std::vector<std::string> added;    ///< names only in the new kernel
  std::vector<std::string> dropped;  ///< names only in the previous kernel
};

/// `fill_identity`: new diagonal entries start at 1 (else every new entry is 0).
/// @throws std::invalid_argument if H_old does not match old_names.
TransferResult transfer_kernel(const Eigen::MatrixXd& H_old, const std::vector<std::string>& old_names,
                               const std::vector<std::string>& new_names, bool fill_identity);

}  // namespace scl::curriculum
