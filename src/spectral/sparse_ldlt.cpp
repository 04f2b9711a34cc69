#include "gfm/spectral/sparse_ldlt.h"
#include "gfm/util/error.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>

namespace gfm {

namespace {

using Index = Eigen::Index;

// Compressed lists: list j is items[start[j] .. start[j+1]).
struct Lists {
  std::vector<Index> start;
  std::vector<int> items;
};

// Elimination tree (parent of each column, -1 at a root) of the symmetric matrix whose
// strictly-upper pattern is `up` (list j: the rows i < j of column j). Liu's algorithm with
// path compression through `ancestor`.
std::vector<int> elimination_tree(const Lists& up, int n) {
  std::vector<int> parent(static_cast<std::size_t>(n), -1), ancestor(static_cast<std::size_t>(n), -1);
  for (int j = 0; j < n; ++j)
    for (Index e = up.start[static_cast<std::size_t>(j)]; e < up.start[static_cast<std::size_t>(j) + 1]; ++e) {
      int r = up.items[static_cast<std::size_t>(e)];
      while (ancestor[static_cast<std::size_t>(r)] != -1 && ancestor[static_cast<std::size_t>(r)] != j) {
        const int t = ancestor[static_cast<std::size_t>(r)];
        ancestor[static_cast<std::size_t>(r)] = j;
        r = t;
      }
      if (ancestor[static_cast<std::size_t>(r)] == -1) {
        ancestor[static_cast<std::size_t>(r)] = j;
        parent[static_cast<std::size_t>(r)] = j;
      }
    }
  return parent;
}

// A postorder of the forest `parent`: post[k] is the k-th node visited, children before their
// parent, children in ascending order.
std::vector<int> postorder(const std::vector<int>& parent) {
  const int n = static_cast<int>(parent.size());
  std::vector<int> head(parent.size(), -1), next(parent.size(), -1), post, stack;
  post.reserve(parent.size());
  for (int j = n - 1; j >= 0; --j) {
    const int p = parent[static_cast<std::size_t>(j)];
    if (p < 0) continue;
    next[static_cast<std::size_t>(j)] = head[static_cast<std::size_t>(p)];
    head[static_cast<std::size_t>(p)] = j;
  }
  for (int root = 0; root < n; ++root) {
    if (parent[static_cast<std::size_t>(root)] >= 0) continue;
    stack.push_back(root);
    while (!stack.empty()) {
      const int top = stack.back();
      const int child = head[static_cast<std::size_t>(top)];
      if (child >= 0) {
        head[static_cast<std::size_t>(top)] = next[static_cast<std::size_t>(child)];
        stack.push_back(child);
      } else {
        stack.pop_back();
        post.push_back(top);
      }
    }
  }
  return post;
}

// Turns per-list counts (start[j + 1] = count of list j, start[0] = 0) into offsets.
void counts_to_offsets(std::vector<Index>& start) {
  for (std::size_t j = 1; j < start.size(); ++j) start[j] += start[j - 1];
}

// A matrix stored by its upper triangle alone would be read as its diagonal: refused.
void refuse_upper_triangle_only(const std::vector<Index>& outer, const std::vector<int>& inner, int n) {
  bool lower = false, upper = false;
  for (int c = 0; c < n; ++c)
    for (Index e = outer[static_cast<std::size_t>(c)]; e < outer[static_cast<std::size_t>(c) + 1]; ++e) {
      lower = lower || inner[static_cast<std::size_t>(e)] > c;
      upper = upper || inner[static_cast<std::size_t>(e)] < c;
    }
  if (upper && !lower) throw InputError("LdltPattern: only the upper triangle is stored; the lower one is read");
}

// The strictly-upper pattern of the symmetric matrix whose lower triangle is stored in
// (outer, inner): list j holds the columns c < j with an entry in row j, ascending.
Lists strictly_upper_pattern(const std::vector<Index>& outer, const std::vector<int>& inner, int n) {
  Lists up;
  up.start.assign(static_cast<std::size_t>(n) + 1, 0);
  for (int c = 0; c < n; ++c)
    for (Index e = outer[static_cast<std::size_t>(c)]; e < outer[static_cast<std::size_t>(c) + 1]; ++e)
      if (inner[static_cast<std::size_t>(e)] > c)
        ++up.start[static_cast<std::size_t>(inner[static_cast<std::size_t>(e)]) + 1];
  counts_to_offsets(up.start);
  up.items.resize(static_cast<std::size_t>(up.start.back()));
  std::vector<Index> fill(up.start.begin(), up.start.end() - 1);
  for (int c = 0; c < n; ++c)
    for (Index e = outer[static_cast<std::size_t>(c)]; e < outer[static_cast<std::size_t>(c) + 1]; ++e) {
      const int r = inner[static_cast<std::size_t>(e)];
      if (r > c) up.items[static_cast<std::size_t>(fill[static_cast<std::size_t>(r)]++)] = c;
    }
  return up;
}

// The forest `parent_old` in the new numbering: the parent of to_new[j] is to_new[parent_old[j]].
std::vector<int> renumbered_tree(const std::vector<int>& parent_old, const std::vector<int>& to_new) {
  std::vector<int> parent(parent_old.size(), -1);
  for (std::size_t j = 0; j < parent_old.size(); ++j) {
    const int p = parent_old[j];
    parent[static_cast<std::size_t>(to_new[j])] = p < 0 ? -1 : to_new[static_cast<std::size_t>(p)];
  }
  return parent;
}

// A's lower triangle in the new numbering, by column (column c holds the rows
// row[start[c] .. start[c+1]), each with the index in A's storage of its value).
struct RenumberedLowerTriangle {
  std::vector<Index> start, source;
  std::vector<int> row;
};

// A's lower triangle in the new numbering, with where each value comes from; and the
// strictly-upper pattern again, renumbered, into `up`.
RenumberedLowerTriangle renumber_lower_triangle(const std::vector<Index>& outer, const std::vector<int>& inner,
                                                const std::vector<int>& to_new, int n, Lists& up) {
  const std::size_t N = static_cast<std::size_t>(n);
  RenumberedLowerTriangle low;
  low.start.assign(N + 1, 0);
  up.start.assign(N + 1, 0);
  auto renumbered = [&](int c, Index e) {
    int a = to_new[static_cast<std::size_t>(inner[static_cast<std::size_t>(e)])];
    int b = to_new[static_cast<std::size_t>(c)];
    if (a < b) std::swap(a, b);
    return std::pair<int, int>(a, b);  // row >= column
  };
  for (int c = 0; c < n; ++c)
    for (Index e = outer[static_cast<std::size_t>(c)]; e < outer[static_cast<std::size_t>(c) + 1]; ++e) {
      if (inner[static_cast<std::size_t>(e)] < c) continue;
      const auto [a, b] = renumbered(c, e);
      ++low.start[static_cast<std::size_t>(b) + 1];
      if (a > b) ++up.start[static_cast<std::size_t>(a) + 1];
    }
  counts_to_offsets(low.start);
  counts_to_offsets(up.start);
  low.row.resize(static_cast<std::size_t>(low.start.back()));
  low.source.resize(static_cast<std::size_t>(low.start.back()));
  up.items.resize(static_cast<std::size_t>(up.start.back()));
  std::vector<Index> fill(low.start.begin(), low.start.end() - 1), fill_up(up.start.begin(), up.start.end() - 1);
  for (int c = 0; c < n; ++c)
    for (Index e = outer[static_cast<std::size_t>(c)]; e < outer[static_cast<std::size_t>(c) + 1]; ++e) {
      if (inner[static_cast<std::size_t>(e)] < c) continue;
      const auto [a, b] = renumbered(c, e);
      const Index at = fill[static_cast<std::size_t>(b)]++;
      low.row[static_cast<std::size_t>(at)] = a;
      low.source[static_cast<std::size_t>(at)] = e;
      if (a > b) up.items[static_cast<std::size_t>(fill_up[static_cast<std::size_t>(a)]++)] = b;
    }
  return low;
}

// Column counts of L (below the diagonal): row k of L is the union of the tree paths from
// each i < k with A(i, k) != 0 up to k.
std::vector<int> factor_column_counts(const Lists& up, const std::vector<int>& parent) {
  const int n = static_cast<int>(parent.size());
  std::vector<int> count(parent.size(), 0), mark(parent.size(), -1);
  for (int k = 0; k < n; ++k) {
    mark[static_cast<std::size_t>(k)] = k;
    for (Index e = up.start[static_cast<std::size_t>(k)]; e < up.start[static_cast<std::size_t>(k) + 1]; ++e)
      for (int r = up.items[static_cast<std::size_t>(e)]; mark[static_cast<std::size_t>(r)] != k;
           r = parent[static_cast<std::size_t>(r)]) {
        ++count[static_cast<std::size_t>(r)];
        mark[static_cast<std::size_t>(r)] = k;
      }
  }
  return count;
}

// A supernode in the making: columns first .. last, with `below` rows of L below them.
struct Run {
  int first, last, below;
  double nonzeros;  // true non-zeros of L in the run's columns, diagonal included
};

// Supernodes, in one pass over the columns. Column j joins the run ending at j-1 when j is
// j-1's parent and L's column j-1 is column j's structure plus j (no explicit zeros). Otherwise
// j starts a run, which is at once merged into the run before it when that run's last column
// has j as its parent and the merged block stays small or holds few explicit zeros (the
// relaxation of Ashcraft and Grimes; the usual thresholds: at most 4 columns, or 16 with
// < 80% zeros, 48 with < 10%, or < 5% zeros at any size, judged when merging; later exact
// extensions only lower the share of zeros). Either way a run is a chain of the tree (each
// column's parent is the next one), so its rows below it are those of its last column.
std::vector<Run> relaxed_supernodes(const std::vector<int>& parent, const std::vector<int>& count) {
  const int n = static_cast<int>(parent.size());
  std::vector<Run> runs;
  for (int j = 0; j < n; ++j) {
    const double nz = count[static_cast<std::size_t>(j)] + 1.0;
    if (j > 0 && parent[static_cast<std::size_t>(j) - 1] == j &&
        count[static_cast<std::size_t>(j) - 1] == count[static_cast<std::size_t>(j)] + 1) {
      runs.back().last = j;
      runs.back().below = count[static_cast<std::size_t>(j)];
      runs.back().nonzeros += nz;
      continue;
    }
    Run next{j, j, count[static_cast<std::size_t>(j)], nz};
    if (!runs.empty() && parent[static_cast<std::size_t>(runs.back().last)] == j) {
      const Run& s = runs.back();
      const double cols = next.last - s.first + 1.0, rows = cols + next.below;
      const double stored = cols * rows - cols * (cols - 1) / 2;
      const double zeros = 1.0 - (s.nonzeros + nz) / stored;
      // The merged run's structure below it is j's: s's columns' rows beyond j lie in L's column j.
      if (cols <= 4 || (cols <= 16 && zeros < 0.8) || (cols <= 48 && zeros < 0.1) || zeros < 0.05) {
        runs.back() = Run{s.first, j, next.below, s.nonzeros + nz};
        continue;
      }
    }
    runs.push_back(next);
  }
  return runs;
}

// The supernodal tree as child lists: the children of s are child_head[s], then
// child_next[child_head[s]], ... (-1 ends a list), in ascending order.
struct SupernodeChildren {
  std::vector<int> count, head, next;
};

// The supernodal tree of `runs` (supernode s's parent holds the tree parent of its last column).
SupernodeChildren supernode_children(const std::vector<Run>& runs, const std::vector<int>& parent) {
  const std::size_t S = runs.size();
  std::vector<int> sn_of(parent.size());
  for (std::size_t s = 0; s < S; ++s)
    for (int j = runs[s].first; j <= runs[s].last; ++j) sn_of[static_cast<std::size_t>(j)] = static_cast<int>(s);
  SupernodeChildren ch;
  ch.count.assign(S, 0);
  ch.head.assign(S, -1);
  ch.next.assign(S, -1);
  for (std::size_t s = S; s-- > 0;) {
    const int p = parent[static_cast<std::size_t>(runs[s].last)];
    if (p < 0) continue;
    const std::size_t ps = static_cast<std::size_t>(sn_of[static_cast<std::size_t>(p)]);
    ++ch.count[ps];
    ch.next[s] = ch.head[ps];
    ch.head[ps] = static_cast<int>(s);
  }
  return ch;
}

}  // namespace

LdltPattern::LdltPattern(const Eigen::SparseMatrix<double>& A) {
  if (A.rows() != A.cols()) throw InputError("LdltPattern: the matrix must be square");
  if (!A.isCompressed()) throw InputError("LdltPattern: the matrix must be compressed");
  n_ = static_cast<int>(A.rows());
  const std::size_t n = static_cast<std::size_t>(n_);
  outer_.assign(A.outerIndexPtr(), A.outerIndexPtr() + n + 1);
  inner_.assign(A.innerIndexPtr(), A.innerIndexPtr() + A.nonZeros());
  refuse_upper_triangle_only(outer_, inner_, n_);

  // 1. Elimination tree of A as given and a postorder of it: a postordered tree keeps every
  // subtree, and every chain of single children, on consecutive columns.
  const std::vector<int> parent_old = elimination_tree(strictly_upper_pattern(outer_, inner_, n_), n_);
  to_old_ = postorder(parent_old);
  to_new_.assign(n, 0);
  for (int j = 0; j < n_; ++j) to_new_[static_cast<std::size_t>(to_old_[static_cast<std::size_t>(j)])] = j;
  const std::vector<int> parent = renumbered_tree(parent_old, to_new_);  // the same tree in the new numbering

  // 2. A's lower triangle in the new numbering, by column, with where each value comes from;
  // and the strictly-upper pattern again, renumbered.
  Lists up;
  RenumberedLowerTriangle low = renumber_lower_triangle(outer_, inner_, to_new_, n_, up);
  entry_start_ = std::move(low.start);
  entry_row_ = std::move(low.row);
  entry_source_ = std::move(low.source);

  // 3. Column counts of L, then 4. the supernodes.
  const std::vector<int> count = factor_column_counts(up, parent);
  factor_nonzeros_ = 0;
  for (int c : count) factor_nonzeros_ += c;
  const std::vector<Run> runs = relaxed_supernodes(parent, count);
  const std::size_t S = runs.size();
  first_.resize(S + 1);
  for (std::size_t s = 0; s < S; ++s) first_[s] = runs[s].first;
  first_[S] = n_;
  SupernodeChildren children = supernode_children(runs, parent);
  children_ = std::move(children.count);

  // 5. Each supernode's rows below it: A's entries in its columns and its children's rows
  // below them.
  std::vector<int> mark(n, -1), rows;
  below_start_.assign(S + 1, 0);
  for (std::size_t s = 0; s < S; ++s) {
    const int last = first_[s + 1] - 1, tag = static_cast<int>(s);
    rows.clear();
    auto add = [&](int r) {
      if (r > last && mark[static_cast<std::size_t>(r)] != tag) {
        mark[static_cast<std::size_t>(r)] = tag;
        rows.push_back(r);
      }
    };
    for (int c = first_[s]; c <= last; ++c)
      for (Index e = entry_start_[static_cast<std::size_t>(c)]; e < entry_start_[static_cast<std::size_t>(c) + 1]; ++e)
        add(entry_row_[static_cast<std::size_t>(e)]);
    for (int t = children.head[s]; t >= 0; t = children.next[static_cast<std::size_t>(t)])
      for (Index e = below_start_[static_cast<std::size_t>(t)]; e < below_start_[static_cast<std::size_t>(t) + 1]; ++e)
        add(below_[static_cast<std::size_t>(e)]);
    GFM_ASSERT(static_cast<int>(rows.size()) == runs[s].below,
               "LdltPattern: supernode structure disagrees with the column counts");
    std::sort(rows.begin(), rows.end());
    below_.insert(below_.end(), rows.begin(), rows.end());
    below_start_[s + 1] = static_cast<Index>(below_.size());
  }

  offset_.assign(S + 1, 0);
  for (std::size_t s = 0; s < S; ++s) {
    const Index cols = first_[s + 1] - first_[s], rows_s = cols + (below_start_[s + 1] - below_start_[s]);
    offset_[s + 1] = offset_[s] + cols * rows_s;
    tallest_ = std::max(tallest_, rows_s);
  }
}

SparseLdlt::SparseLdlt(std::shared_ptr<const LdltPattern> pattern) : p_(std::move(pattern)) {
  if (!p_) throw InputError("SparseLdlt: no pattern");
}

bool SparseLdlt::factorize(const Eigen::SparseMatrix<double>& A, bool keep_factor) {
  const LdltPattern& P = *p_;
  const std::size_t n = static_cast<std::size_t>(P.n_);
  if (A.rows() != P.n_ || A.cols() != P.n_ || !A.isCompressed() ||
      static_cast<std::size_t>(A.nonZeros()) != P.inner_.size() ||
      !std::equal(P.outer_.begin(), P.outer_.end(), A.outerIndexPtr()) ||
      !std::equal(P.inner_.begin(), P.inner_.end(), A.innerIndexPtr()))
    throw InputError("SparseLdlt::factorize: the matrix does not have the pattern's sparsity structure");
  ok_ = solvable_ = false;
  negative_ = 0;
  if (keep_factor)
    values_.resize(static_cast<std::size_t>(P.stored_entries()));
  else
    std::vector<double>().swap(values_);
  d_.resize(P.n_);
  const double* a = A.valuePtr();
  const std::size_t S = static_cast<std::size_t>(P.supernodes());

  // Multifrontal: supernode s (children first) gathers A's columns and its children's update
  // matrices into a dense front over its rows, factors its own columns and passes the Schur
  // complement on its rows below to its parent. In a postorder the children's updates are the
  // last ones made, so they sit on a stack.
  std::vector<int> local(n, -1);  // row -> position in the current front
  std::vector<Eigen::MatrixXd> updates;
  std::vector<std::size_t> update_of;  // the supernode of each update
  Eigen::MatrixXd front;
  Eigen::VectorXd scaled;
  for (std::size_t s = 0; s < S; ++s) {
    const int f = P.first_[s];
    const Index nc = P.first_[s + 1] - f, nb = P.below_start_[s + 1] - P.below_start_[s], nr = nc + nb;
    const int* below = P.below_.data() + P.below_start_[s];
    for (Index c = 0; c < nc; ++c) local[static_cast<std::size_t>(f + c)] = static_cast<int>(c);
    for (Index b = 0; b < nb; ++b) local[static_cast<std::size_t>(below[b])] = static_cast<int>(nc + b);
    front.setZero(nr, nr);
    for (Index c = 0; c < nc; ++c)
      for (Index e = P.entry_start_[static_cast<std::size_t>(f + c)];
           e < P.entry_start_[static_cast<std::size_t>(f + c) + 1]; ++e)
        front(local[static_cast<std::size_t>(P.entry_row_[static_cast<std::size_t>(e)])], c) +=
            a[P.entry_source_[static_cast<std::size_t>(e)]];
    for (int child = 0; child < P.children_[s]; ++child) {
      const Eigen::MatrixXd& U = updates.back();
      const std::size_t t = update_of.back();
      const int* rows_t = P.below_.data() + P.below_start_[t];
      const Index m = U.rows();
      for (Index j = 0; j < m; ++j) {
        const int lj = local[static_cast<std::size_t>(rows_t[j])];
        for (Index i = j; i < m; ++i) front(local[static_cast<std::size_t>(rows_t[i])], lj) += U(i, j);
      }
      updates.pop_back();
      update_of.pop_back();
    }

    // Dense L D L^T of the front's first nc columns, column by column (left-looking).
    scaled.resize(nc);
    for (Index j = 0; j < nc; ++j) {
      if (j > 0) {
        for (Index k = 0; k < j; ++k) scaled(k) = front(j, k) * d_(f + k);
        front.col(j).tail(nr - j).noalias() -= front.block(j, 0, nr - j, j) * scaled.head(j);
      }
      const double pivot = front(j, j);
      if (!std::isfinite(pivot) || pivot == 0) return false;
      d_(f + j) = pivot;
      if (pivot < 0) ++negative_;
      front.col(j).tail(nr - j - 1) /= pivot;
    }
    if (nb > 0) {
      // Update for the parent: F22 - L21 D1 L21^T, lower triangle.
      const Eigen::MatrixXd LD = front.bottomLeftCorner(nb, nc) * d_.segment(f, nc).asDiagonal();
      Eigen::MatrixXd U = front.bottomRightCorner(nb, nb);
      U.triangularView<Eigen::Lower>() -= LD * front.bottomLeftCorner(nb, nc).transpose();
      updates.push_back(std::move(U));
      update_of.push_back(s);
    }
    if (keep_factor) Eigen::Map<Eigen::MatrixXd>(values_.data() + P.offset_[s], nr, nc) = front.leftCols(nc);
  }
  if (!d_.allFinite()) return false;
  if (!keep_factor) {
    ok_ = true;
    return true;
  }
  work_.resize(P.n_);
  gather_.resize(P.tallest_);
  ok_ = solvable_ = true;
  return true;
}

void SparseLdlt::solve_in_place(double* x) const {
  GFM_ASSERT(solvable_, "SparseLdlt::solve_in_place: no successful factorization kept");
  const LdltPattern& P = *p_;
  const std::size_t S = static_cast<std::size_t>(P.supernodes());
  for (int j = 0; j < P.n_; ++j) work_(j) = x[P.to_old_[static_cast<std::size_t>(j)]];
  // Supernode s's block B is rows r_0 .. r_nr-1 (its own columns, then its rows below) by its
  // columns. Its part of x is gathered into y = x(r), updated with B's columns below their
  // diagonal (contiguous in memory), and scattered back. Most supernodes are a few columns
  // wide, so this beats calls to dense triangular-solve and matrix-vector kernels.
  using Vec = Eigen::Map<Eigen::VectorXd>;
  using ConstVec = Eigen::Map<const Eigen::VectorXd>;
  double* y = gather_.data();
  struct Block {
    int first;
    Index nc, nb, nr;
    const int* below;
    const double* B;
  };
  auto gather = [&](std::size_t s) {
    Block b;
    b.first = P.first_[s];
    b.nc = P.first_[s + 1] - b.first;
    b.nb = P.below_start_[s + 1] - P.below_start_[s];
    b.nr = b.nc + b.nb;
    b.below = P.below_.data() + P.below_start_[s];
    b.B = values_.data() + P.offset_[s];
    for (Index c = 0; c < b.nc; ++c) y[c] = work_(b.first + c);
    for (Index i = 0; i < b.nb; ++i) y[b.nc + i] = work_(b.below[i]);
    return b;
  };
  // L z = b: column j of B takes y_j times itself off the rows after j.
  for (std::size_t s = 0; s < S; ++s) {
    const Block b = gather(s);
    for (Index j = 0; j < b.nc; ++j)
      if (b.nr - j - 1 > 0) Vec(y + j + 1, b.nr - j - 1) -= y[j] * ConstVec(b.B + j * b.nr + j + 1, b.nr - j - 1);
    for (Index c = 0; c < b.nc; ++c) work_(b.first + c) = y[c];
    for (Index i = 0; i < b.nb; ++i) work_(b.below[i]) = y[b.nc + i];
  }
  work_.array() /= d_.array();
  // L^T x = z, in reverse: y_j loses B's column j below the diagonal dotted with the rows after j.
  for (std::size_t s = S; s-- > 0;) {
    const Block b = gather(s);
    for (Index j = b.nc; j-- > 0;)
      if (b.nr - j - 1 > 0)
        y[j] -= ConstVec(b.B + j * b.nr + j + 1, b.nr - j - 1).dot(ConstVec(y + j + 1, b.nr - j - 1));
    for (Index c = 0; c < b.nc; ++c) work_(b.first + c) = y[c];
  }
  for (int j = 0; j < P.n_; ++j) x[P.to_old_[static_cast<std::size_t>(j)]] = work_(j);
}

}  // namespace gfm
