#include "curriculum/kernel_transfer.hpp"

#include <stdexcept>

namespace scl::curriculum {

TransferResult transfer_kernel(const Eigen::MatrixXd& H_old, const std::vector<std::string>& old_names,
                               const std::vector<std::string>& new_names, bool fill_identity) {
  const auto d_old = static_cast<Eigen::Index>(old_names.size());
  if (H_old.rows() != d_old || H_old.cols() != d_old)
    throw std::invalid_argument("transfer_kernel: H_old must be square with one row per name");
  const auto d = static_cast<Eigen::Index>(new_names.size());
  TransferResult out;
  out.H = Eigen::MatrixXd::Zero(d, d);
  if (fill_identity) out.H.setIdentity();
  out.source_index.assign(new_names.size(), -1);
  for (std::size_t i = 0; i < new_names.size(); ++i) {
    for (std::size_t j = 0; j < old_names.size(); ++j)
      if (old_names[j] == new_names[i]) out.source_index[i] = static_cast<int>(j);
    (out.source_index[i] >= 0 ? out.carried : out.added).push_back(new_names[i]);
  }
  for (const auto& name : old_names) {
    bool kept = false;
    for (const auto& n : new_names) kept = kept || n == name;
    if (!kept) out.dropped.push_back(name);
  }
  for (Eigen::Index i = 0; i < d; ++i) {
    const int si = out.source_index[static_cast<std::size_t>(i)];
    if (si < 0) continue;
    for (Eigen::Index j = 0; j < d; ++j) {
      const int sj = out.source_index[static_cast<std::size_t>(j)];
      if (sj < 0) continue;
      out.H(i, j) = H_old(si, sj);
      ++out.copied_entries;
    }
  }
  return out;
}

}  // namespace scl::curriculum
