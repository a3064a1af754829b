#pragma once
// The visitor of several lambdas for std::visit: std::visit(Overloaded{f, g}, variant).

namespace scl {

template <class... Ts>
struct Overloaded : Ts... {
  using Ts::operator()...;
};
template <class... Ts>
Overloaded(Ts...) -> Overloaded<Ts...>;

}  // namespace scl
