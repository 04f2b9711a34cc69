// Disjoint sets over 0..n-1 (private to the library). unite() keeps the smaller index as
// the root, so roots are deterministic.
#pragma once

#include <numeric>
#include <vector>

namespace gfm {

class UnionFind {
 public:
  explicit UnionFind(int n) : parent_(static_cast<std::size_t>(n)) { std::iota(parent_.begin(), parent_.end(), 0); }
  int find(int x) {
    while (at(x) != x) {
      at(x) = at(at(x));  // path halving
      x = at(x);
    }
    return x;
  }
  void unite(int x, int y) {
    x = find(x);
    y = find(y);
    if (x < y)
      at(y) = x;
    else if (y < x)
      at(x) = y;
  }

 private:
  int& at(int x) { return parent_[static_cast<std::size_t>(x)]; }
  std::vector<int> parent_;
};

}  // namespace gfm
