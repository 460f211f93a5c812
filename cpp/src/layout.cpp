#include "sgbot/layout.hpp"

#include <algorithm>
#include <cmath>
#include <deque>
#include <stdexcept>
#include <string>

namespace sgbot::layout {

namespace {

void check_indices(const std::vector<std::int64_t>& idx, std::int64_t n, const char* name) {
  for (const std::int64_t i : idx)
    if (i < 0 || i >= n)
      throw std::invalid_argument(std::string(name) + ": index " + std::to_string(i) + " outside [0, " +
                                  std::to_string(n) + ")");
}

void check_axes(const std::vector<std::int64_t>& axes, const char* name) {
  for (const std::int64_t k : axes)
    if (k != 0 && k != 1)
      throw std::invalid_argument(std::string(name) + ": axis must be 0 or 1, got " + std::to_string(k));
}

template <class... Lists>
void check_lengths(const char* name, std::size_t n, const Lists&... lists) {
  if (((lists.size() != n) || ...))
    throw std::invalid_argument(std::string(name) + ": the arrays of this term differ in length");
}

inline double sign_of(double d) {
  return d >= 0.0 ? 1.0 : -1.0;
}

}  // namespace

void check_terms(const Terms& t) {
  const std::int64_t n = t.num_nodes;
  if (n < 0) throw std::invalid_argument("num_nodes: must be >= 0");
  check_lengths("order", t.order_a.size(), t.order_b, t.order_axis, t.order_sign, t.order_clear,
                t.order_space);
  check_lengths("align", t.align_a.size(), t.align_b, t.align_axis, t.align_offset);
  check_lengths("close", t.close_a.size(), t.close_b, t.close_limit, t.close_dz);
  check_lengths("symmetric", t.sym_a.size(), t.sym_b);
  check_lengths("support", t.support_a.size(), t.support_b, t.support_limit_x, t.support_limit_y);
  check_lengths("pair", t.pair_a.size(), t.pair_b, t.pair_gap_x, t.pair_gap_y);
  check_indices(t.order_a, n, "order_a");
  check_indices(t.order_b, n, "order_b");
  check_axes(t.order_axis, "order_axis");
  check_indices(t.align_a, n, "align_a");
  check_indices(t.align_b, n, "align_b");
  check_axes(t.align_axis, "align_axis");
  check_indices(t.close_a, n, "close_a");
  check_indices(t.close_b, n, "close_b");
  check_indices(t.sym_a, n, "sym_a");
  check_indices(t.sym_b, n, "sym_b");
  check_indices(t.support_a, n, "support_a");
  check_indices(t.support_b, n, "support_b");
  check_indices(t.pair_a, n, "pair_a");
  check_indices(t.pair_b, n, "pair_b");
  check_indices(t.pull_nodes, n, "pull_nodes");
}

double cost(const Terms& t, const Weights& w, double soft, double pull, const Centres& P, const Centres* home,
            const std::vector<std::int64_t>& variable, Centres* G) {
  if (G) G->setZero(P.rows(), 2);
  double c = 0.0;
  auto add = [G](std::int64_t row, std::int64_t col, double g) {
    if (G) (*G)(row, col) += g;
  };
  if (home) {
    for (const std::int64_t i : variable)
      for (int k = 0; k < 2; ++k) {
        const double d = P(i, k) - (*home)(i, k);
        c += w.home * d * d;
        add(i, k, 2.0 * w.home * d);
      }
  }
  for (std::size_t e = 0; e < t.order_a.size(); ++e) {
    const std::int64_t a = t.order_a[e], b = t.order_b[e], k = t.order_axis[e];
    const double s = t.order_sign[e];
    const double v = s * (P(a, k) - P(b, k)) + t.order_clear[e];
    if (v > 0.0) {
      c += w.hard * v * v;
      add(a, k, 2.0 * w.hard * v * s);
      add(b, k, -2.0 * w.hard * v * s);
    }
    if (soft != 0.0) {
      const double u = s * (P(b, k) - P(a, k)) - t.order_space[e];
      c += soft * w.space * u * u;
      add(b, k, 2.0 * soft * w.space * u * s);
      add(a, k, -2.0 * soft * w.space * u * s);
    }
  }
  if (soft != 0.0) {
    for (std::size_t e = 0; e < t.align_a.size(); ++e) {
      const std::int64_t a = t.align_a[e], b = t.align_b[e], k = t.align_axis[e];
      const double v = P(a, k) - P(b, k) - t.align_offset[e];
      c += soft * w.align * v * v;
      add(a, k, 2.0 * soft * w.align * v);
      add(b, k, -2.0 * soft * w.align * v);
    }
  }
  for (std::size_t e = 0; e < t.close_a.size(); ++e) {
    const std::int64_t a = t.close_a[e], b = t.close_b[e];
    const double dx = P(a, 0) - P(b, 0), dy = P(a, 1) - P(b, 1), dz = t.close_dz[e];
    const double d = std::sqrt(dx * dx + dy * dy + dz * dz + 1e-12);
    const double v = d - t.close_limit[e];
    if (v > 0.0) {
      c += w.hard * v * v;
      const double f = 2.0 * w.hard * v / d;
      add(a, 0, f * dx);
      add(a, 1, f * dy);
      add(b, 0, -f * dx);
      add(b, 1, -f * dy);
    }
  }
  for (std::size_t e = 0; e < t.sym_a.size(); ++e) {
    const std::int64_t a = t.sym_a[e], b = t.sym_b[e];
    const double dx = P(a, 0) - P(b, 0), dy = P(a, 1) - P(b, 1);
    const int k = std::abs(dx) <= std::abs(dy) ? 0 : 1;  // ties go to x, as argmin does
    const double v = k == 0 ? dx : dy;
    c += w.hard * v * v;
    add(a, k, 2.0 * w.hard * v);
    add(b, k, -2.0 * w.hard * v);
  }
  for (std::size_t e = 0; e < t.support_a.size(); ++e) {
    const std::int64_t a = t.support_a[e], b = t.support_b[e];
    const double limit[2] = {t.support_limit_x[e], t.support_limit_y[e]};
    for (int k = 0; k < 2; ++k) {
      const double d = P(a, k) - P(b, k);
      const double v = std::abs(d) - limit[k];
      double g = 2.0 * soft * w.centre * d;
      c += soft * w.centre * d * d;
      if (v > 0.0) {
        c += w.hard * v * v;
        g += 2.0 * w.hard * v * sign_of(d);
      }
      add(a, k, g);
      add(b, k, -g);
    }
  }
  for (std::size_t e = 0; e < t.pair_a.size(); ++e) {
    const std::int64_t a = t.pair_a[e], b = t.pair_b[e];
    const double dx = P(a, 0) - P(b, 0), dy = P(a, 1) - P(b, 1);
    const double px = t.pair_gap_x[e] - std::abs(dx), py = t.pair_gap_y[e] - std::abs(dy);
    if (px > 0.0 && py > 0.0) {
      const int k = px <= py ? 0 : 1;
      const double v = k == 0 ? px : py;
      c += w.hard * v * v;
      const double g = -2.0 * w.hard * v * sign_of(k == 0 ? dx : dy);
      add(a, k, g);
      add(b, k, -g);
    }
  }
  if (pull != 0.0) {
    for (const std::int64_t i : t.pull_nodes) {
      const double dx = P(i, 0) - t.centre_x, dy = P(i, 1) - t.centre_y;
      c += pull * (dx * dx + dy * dy);
      add(i, 0, 2.0 * pull * dx);
      add(i, 1, 2.0 * pull * dy);
    }
  }
  return c;
}

MinimizeResult minimize(const Terms& t, const Weights& w, double soft, double pull, const Centres& P0,
                        const Centres* home, const std::vector<std::int64_t>& variable, const Centres& lo,
                        const Centres& hi, const MinimizeOptions& opt) {
  const std::int64_t n = t.num_nodes;
  if (P0.rows() != n || lo.rows() != n || hi.rows() != n || (home && home->rows() != n))
    throw std::invalid_argument("P0, lo, hi and home must have num_nodes rows");
  check_indices(variable, n, "variable");
  if (opt.max_iter < 1 || opt.memory < 1) throw std::invalid_argument("max_iter and memory must be >= 1");

  const Eigen::Index m = static_cast<Eigen::Index>(variable.size()) * 2;
  Eigen::VectorXd xlo(m), xhi(m), x(m);
  for (std::size_t j = 0; j < variable.size(); ++j)
    for (int k = 0; k < 2; ++k) {
      const Eigen::Index q = static_cast<Eigen::Index>(2 * j + k);
      xlo(q) = lo(variable[j], k);
      xhi(q) = hi(variable[j], k);
      x(q) = std::min(std::max(P0(variable[j], k), xlo(q)), xhi(q));  // np.clip: max then min
    }

  MinimizeResult result;
  Centres P = P0, G;
  auto evaluate = [&](const Eigen::VectorXd& xv, Eigen::VectorXd& gv) {
    for (std::size_t j = 0; j < variable.size(); ++j) {
      P(variable[j], 0) = xv(static_cast<Eigen::Index>(2 * j));
      P(variable[j], 1) = xv(static_cast<Eigen::Index>(2 * j + 1));
    }
    const double f = cost(t, w, soft, pull, P, home, variable, &G);
    gv.resize(m);
    for (std::size_t j = 0; j < variable.size(); ++j) {
      gv(static_cast<Eigen::Index>(2 * j)) = G(variable[j], 0);
      gv(static_cast<Eigen::Index>(2 * j + 1)) = G(variable[j], 1);
    }
    ++result.evaluations;
    return f;
  };
  auto clip = [&](const Eigen::VectorXd& v) { return v.cwiseMax(xlo).cwiseMin(xhi).eval(); };

  Eigen::VectorXd g, gn, xn, q, d;
  double f = evaluate(x, g);
  std::deque<Eigen::VectorXd> S, Y;
  std::vector<double> alphas;
  int stall = 0;
  constexpr double eps = 1e-12;
  for (int it = 0; it < opt.max_iter && m > 0; ++it) {
    result.iterations = it + 1;
    const Eigen::VectorXd pg = x - clip(x - g);
    if (pg.cwiseAbs().maxCoeff() < opt.gtol) break;
    Eigen::VectorXd free(m);
    for (Eigen::Index i = 0; i < m; ++i)
      free(i) = ((x(i) <= xlo(i) + eps && g(i) > 0) || (x(i) >= xhi(i) - eps && g(i) < 0)) ? 0.0 : 1.0;
    q = g.cwiseProduct(free);
    alphas.clear();
    for (std::size_t h = S.size(); h-- > 0;) {
      const double a = S[h].dot(q) / Y[h].dot(S[h]);
      alphas.push_back(a);
      q = q - (a * Y[h]).cwiseProduct(free);
    }
    if (!S.empty()) q = q * (S.back().dot(Y.back()) / Y.back().dot(Y.back()));
    for (std::size_t h = 0; h < S.size(); ++h) {
      const double a = alphas[S.size() - 1 - h];
      const double b = Y[h].dot(q) / Y[h].dot(S[h]);
      q = q + ((a - b) * S[h]).cwiseProduct(free);
    }
    d = -q.cwiseProduct(free);
    if (d.dot(g) >= 0) {
      d = -g.cwiseProduct(free);
      S.clear();
      Y.clear();
    }
    const double big = d.cwiseAbs().maxCoeff();
    if (big == 0.0) break;
    if (big > opt.max_step) d *= opt.max_step / big;
    double step = 1.0, fn = f;
    bool accepted = false;
    for (int ls = 0; ls < 20; ++ls) {
      xn = clip(x + step * d);
      fn = evaluate(xn, gn);
      if (fn <= f + 1e-4 * g.dot(xn - x)) {
        accepted = true;
        break;
      }
      step *= 0.5;
    }
    if (!accepted) break;
    Eigen::VectorXd s = xn - x, y = gn - g;
    if (s.dot(y) > 1e-14) {
      S.push_back(std::move(s));
      Y.push_back(std::move(y));
      if (static_cast<int>(S.size()) > opt.memory) {
        S.pop_front();
        Y.pop_front();
      }
    }
    stall = (f - fn <= opt.ftol * std::max(1.0, std::abs(f))) ? stall + 1 : 0;
    x = xn;
    f = fn;
    g = gn;
    if (stall >= 3) break;
  }
  for (std::size_t j = 0; j < variable.size(); ++j) {
    P(variable[j], 0) = x(static_cast<Eigen::Index>(2 * j));
    P(variable[j], 1) = x(static_cast<Eigen::Index>(2 * j + 1));
  }
  result.P = std::move(P);
  result.cost = f;
  return result;
}

}  // namespace sgbot::layout
