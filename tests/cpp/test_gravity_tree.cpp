// Unit tests of the USER-RUBBLE gravity library (src/USER-RUBBLE/rubble_gravity_tree.h), without
// LAMMPS: every case compares the library's field with an exact O(N^2) direct sum written here
// (docs/model.md eq. (12)) or with an analytic field. Run all cases with `test_gravity_tree`, one
// with `test_gravity_tree NAME` (ctest runs each case as gravity_tree.NAME). Every case prints
// the figures it checks.

#include "check.h"
#include "rubble_gravity_tree.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <functional>
#include <limits>
#include <string>
#include <vector>

using rubble::gravity::Interactions;
using rubble::gravity::Mode;
using rubble::gravity::Settings;
using rubble::gravity::Tree;

namespace {

constexpr double G = 6.674e-11;

// a small deterministic generator (splitmix64), the same on every platform
struct Rng {
  uint64_t s;
  explicit Rng(uint64_t seed) : s(seed) {}
  double uniform()
  {
    uint64_t z = (s += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    z ^= z >> 31;
    return (z >> 11) * (1.0 / 9007199254740992.0);
  }
};

struct Body {
  std::vector<double> x, m;
  int n() const { return static_cast<int>(m.size()); }
};

// n points uniform in a ball of radius r, masses of spheres with radii spread over a factor 3
// (masses over a factor 27) when polydisperse
Body random_ball(int n, double radius, uint64_t seed, bool polydisperse)
{
  Rng rng(seed);
  Body b;
  while (b.n() < n) {
    const double p[3] = {2 * rng.uniform() - 1, 2 * rng.uniform() - 1, 2 * rng.uniform() - 1};
    if (p[0] * p[0] + p[1] * p[1] + p[2] * p[2] > 1.0) continue;
    for (double c : p) b.x.push_back(radius * c);
    const double s = polydisperse ? 1.0 + 2.0 * rng.uniform() : 1.0;
    b.m.push_back(1.0e6 * s * s * s);
  }
  return b;
}

// fcc lattice of spacing a cut to a ball of radius r, equal masses m0
Body fcc_ball(double a, double radius, double m0)
{
  static const double basis[4][3] = {{0, 0, 0}, {0.5, 0.5, 0}, {0.5, 0, 0.5}, {0, 0.5, 0.5}};
  Body b;
  const int k = static_cast<int>(radius / a) + 1;
  for (int i = -k; i <= k; ++i)
    for (int j = -k; j <= k; ++j)
      for (int l = -k; l <= k; ++l)
        for (const auto &o : basis) {
          const double p[3] = {(i + o[0]) * a, (j + o[1]) * a, (l + o[2]) * a};
          if (p[0] * p[0] + p[1] * p[1] + p[2] * p[2] > radius * radius) continue;
          for (double c : p) b.x.push_back(c);
          b.m.push_back(m0);
        }
  return b;
}

struct Field {
  std::vector<double> a, phi;
  Interactions nint;
};

// the exact field by the double sum (long double accumulation), eq. (12) without softening
Field direct_sum(const Body &b)
{
  const int n = b.n();
  Field f;
  f.a.assign(3 * (size_t) n, 0.0);
  f.phi.assign(n, 0.0);
  for (int i = 0; i < n; ++i) {
    long double ax = 0, ay = 0, az = 0, ph = 0;
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      const double dx = b.x[3 * j] - b.x[3 * i], dy = b.x[3 * j + 1] - b.x[3 * i + 1],
                   dz = b.x[3 * j + 2] - b.x[3 * i + 2];
      const double r = std::sqrt(dx * dx + dy * dy + dz * dz);
      const double mr3 = b.m[j] / (r * r * r);
      ax += mr3 * dx;
      ay += mr3 * dy;
      az += mr3 * dz;
      ph -= b.m[j] / r;
    }
    f.a[3 * i] = G * (double) ax;
    f.a[3 * i + 1] = G * (double) ay;
    f.a[3 * i + 2] = G * (double) az;
    f.phi[i] = G * (double) ph;
  }
  return f;
}

Settings settings(Mode mode, double theta, int order, bool simd = true)
{
  Settings s;
  s.G = G;
  s.mode = mode;
  s.theta = theta;
  s.order = order;
  s.simd = simd;
  return s;
}

Field library(const Body &b, const Settings &s, const char *target = nullptr)
{
  Tree tree(s);
  tree.build(b.n(), b.x.data(), b.m.data());
  Field f;
  f.a.assign(3 * (size_t) b.n(), std::numeric_limits<double>::quiet_NaN());
  f.phi.assign(b.n(), std::numeric_limits<double>::quiet_NaN());
  f.nint = tree.evaluate(target, f.a.data(), f.phi.data());
  return f;
}

double norm3(const double *v)
{
  return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

struct Errors {
  double rms, max, phimax;
};

// relative force error per particle |a - a_ref| / |a_ref|: RMS and maximum; and the largest
// relative potential error
Errors errors(const Field &f, const Field &ref)
{
  const size_t n = ref.phi.size();
  double s2 = 0.0, mx = 0.0, pmx = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const double d[3] = {f.a[3 * i] - ref.a[3 * i], f.a[3 * i + 1] - ref.a[3 * i + 1],
                         f.a[3 * i + 2] - ref.a[3 * i + 2]};
    const double e = norm3(d) / norm3(&ref.a[3 * i]);
    s2 += e * e;
    mx = std::max(mx, e);
    pmx = std::max(pmx, std::fabs(f.phi[i] - ref.phi[i]) / std::fabs(ref.phi[i]));
  }
  return {std::sqrt(s2 / n), mx, pmx};
}

const char *mode_name(Mode m)
{
  return m == Mode::tree ? "tree" : (m == Mode::fmm ? "fmm" : "direct");
}

// ---- the cases ------------------------------------------------------------------------------

// theta = 0 opens every cell: every mode, order and kernel is the exact sum
void exact_theta0()
{
  const Body b = random_ball(1000, 500.0, 11, true);
  const Field ref = direct_sum(b);
  for (Mode mode : {Mode::direct, Mode::tree, Mode::fmm})
    for (int order : {0, 2, 3})
      for (bool simd : {true, false}) {
        Settings s = settings(mode, 0.0, order, simd);
        s.leaf = 4;    // a deep tree, so that opening reaches every level
        s.ngroup = 16;
        const Field f = library(b, s);
        const Errors e = errors(f, ref);
        std::printf("  %-6s order %d simd %d: max rel. force error %.2e, potential %.2e, "
                    "pp terms/particle %.1f, cell terms %.0f, cell-cell %.0f\n",
                    mode_name(mode), order, simd, e.max, e.phimax, f.nint.pp / b.n(), f.nint.pc,
                    f.nint.cc);
        CHECK_MSG(e.max < 1e-12, "max rel. error %.3g", e.max);
        CHECK_MSG(e.phimax < 1e-12, "max rel. potential error %.3g", e.phimax);
        CHECK_MSG(f.nint.pp == (double) b.n() * b.n(), "pp %.0f", f.nint.pp);
        CHECK_MSG(f.nint.pc == 0.0 && f.nint.cc == 0.0, "pc %.0f cc %.0f", f.nint.pc, f.nint.cc);
      }
}

// the error falls as theta falls (tree and fmm, octupole)
void error_falls_with_theta()
{
  const Body b = random_ball(3000, 500.0, 12, true);
  const Field ref = direct_sum(b);
  for (Mode mode : {Mode::tree, Mode::fmm}) {
    double last = 1.0;
    for (double theta : {0.8, 0.6, 0.4, 0.25}) {
      const Errors e = errors(library(b, settings(mode, theta, 3)), ref);
      std::printf("  %-4s theta %.2f: RMS rel. error %.3e, max %.3e\n", mode_name(mode), theta,
                  e.rms, e.max);
      CHECK_MSG(e.rms < 0.7 * last, "%s theta %.2f: RMS %.3g not below 0.7 x %.3g", mode_name(mode),
                theta, e.rms, last);
      last = e.rms;
    }
  }
}

// the error falls with the multipole order (monopole, quadrupole, octupole) at fixed theta
void error_falls_with_order()
{
  const Body b = random_ball(3000, 500.0, 13, true);
  const Field ref = direct_sum(b);
  for (Mode mode : {Mode::tree, Mode::fmm}) {
    double last = 1.0;
    for (int order : {0, 2, 3}) {
      const Errors e = errors(library(b, settings(mode, 0.5, order)), ref);
      std::printf("  %-4s order %d: RMS rel. error %.3e, max %.3e\n", mode_name(mode), order, e.rms,
                  e.max);
      CHECK_MSG(e.rms < 0.7 * last, "%s order %d: RMS %.3g not below 0.7 x %.3g", mode_name(mode),
                order, e.rms, last);
      last = e.rms;
    }
  }
}

// default settings (theta 0.5, octupole) on a polydisperse ball: RMS relative error < 1e-3
void rms_default_theta()
{
  const Body b = random_ball(4000, 500.0, 14, true);
  const Field ref = direct_sum(b);
  for (Mode mode : {Mode::tree, Mode::fmm}) {
    Settings s;
    s.G = G;
    s.mode = mode;
    const Field f = library(b, s);
    const Errors e = errors(f, ref);
    std::printf("  %-4s defaults (theta %.2f, order %d): RMS rel. error %.3e, max %.3e, "
                "terms/particle %.0f (direct: %d)\n",
                mode_name(mode), s.theta, s.order, e.rms, e.max, (f.nint.pp + f.nint.pc) / b.n(),
                b.n());
    CHECK_MSG(e.rms < 1e-3, "%s: RMS %.3g", mode_name(mode), e.rms);
    CHECK_MSG(e.max < 3e-2, "%s: max %.3g", mode_name(mode), e.max);
    CHECK_MSG(f.nint.pp + f.nint.pc < 0.3 * b.n() * (double) b.n(), "not a tree: %.0f terms",
              f.nint.pp + f.nint.pc);
  }
}

// inside a uniform ball a = -G M r / R^3 = -(4 pi / 3) G rho r (shell theorem). An fcc lattice
// cut to a ball: centrosymmetric about every site, so the near field cancels and only the
// stepped surface scatters the field (a random ball would scatter by ~1/sqrt(N enclosed)).
void uniform_ball_interior()
{
  const double a0 = 20.0, radius = 200.0, m0 = 1.0e7;
  const Body b = fcc_ball(a0, radius, m0);
  const double rho = m0 / (a0 * a0 * a0 / 4.0);
  const double k = -4.0 * M_PI / 3.0 * G * rho;    // a_r = k r
  for (Mode mode : {Mode::tree, Mode::fmm, Mode::direct}) {
    const Field f = library(b, settings(mode, 0.4, 3));
    double worst = 0.0, num = 0.0, den = 0.0, tang = 0.0;
    int ninner = 0;
    for (int i = 0; i < b.n(); ++i) {
      const double *x = &b.x[3 * i];
      const double r = norm3(x);
      if (r < 0.1 * radius || r > 0.8 * radius) continue;
      const double *a = &f.a[3 * i];
      const double ar = (a[0] * x[0] + a[1] * x[1] + a[2] * x[2]) / r;
      const double at[3] = {a[0] - ar * x[0] / r, a[1] - ar * x[1] / r, a[2] - ar * x[2] / r};
      worst = std::max(worst, std::fabs(ar / (k * r) - 1.0));
      tang = std::max(tang, norm3(at) / std::fabs(ar));
      num += ar * r;
      den += r * r;
      ++ninner;
    }
    const double slope = num / den;
    std::printf("  %-6s N = %d, %d inside 0.1 R < r < 0.8 R: max |a_r / (-G M r / R^3) - 1| "
                "= %.2e, fitted slope / expected - 1 = %.2e, max tangential / radial %.2e\n",
                mode_name(mode), b.n(), ninner, worst, slope / k - 1.0, tang);
    CHECK_MSG(ninner > 500, "%d", ninner);
    CHECK_MSG(worst < 0.02, "%s: %.3g", mode_name(mode), worst);
    CHECK_MSG(std::fabs(slope / k - 1.0) < 5e-3, "%s: %.3g", mode_name(mode), slope / k - 1.0);
  }
}

// mode fmm against the direct sum and against mode tree, on the default and on small leaves
// (cell-cell terms at several levels of the tree)
void fmm_against_direct()
{
  const Body b = random_ball(3000, 500.0, 15, true);
  const Field ref = direct_sum(b);
  const Field tree = library(b, settings(Mode::tree, 0.5, 3));
  for (int leaf : {0, 4}) {
    Settings s = settings(Mode::fmm, 0.5, 3);
    s.leaf = leaf;
    s.ngroup = leaf ? 16 : 0;
    const Field f = library(b, s);
    const Errors e = errors(f, ref), et = errors(f, tree);
    std::printf("  fmm leaf %d: RMS rel. error %.3e (max %.3e, potential %.2e); against tree: "
                "RMS %.3e; cell-cell terms/particle %.2f\n",
                Tree(s).settings().leaf, e.rms, e.max, e.phimax, et.rms, f.nint.cc / b.n());
    CHECK_MSG(e.rms < 1e-3, "RMS %.3g", e.rms);
    CHECK_MSG(e.phimax < 5e-4, "potential %.3g", e.phimax);
    CHECK_MSG(et.rms < 2e-3, "against tree %.3g", et.rms);
    CHECK_MSG(f.nint.cc > 0.0, "no cell-cell terms");
  }
  for (bool simd : {true, false}) {
    const Errors e = errors(library(b, settings(Mode::direct, 0.5, 3, simd)), ref);
    CHECK_MSG(e.max < 1e-12, "direct simd %d: %.3g", simd, e.max);
  }
}

// the field does not depend on where the body sits: a shift of every position changes the
// forces by round-off only
void translation_invariance()
{
  const Body b = random_ball(3000, 500.0, 16, true);
  for (Mode mode : {Mode::tree, Mode::fmm, Mode::direct}) {
    const Field f0 = library(b, settings(mode, 0.5, 3));
    for (double shift : {1.0e3, -3.7e4}) {
      Body c = b;
      for (int i = 0; i < c.n(); ++i) {
        c.x[3 * i] += shift;
        c.x[3 * i + 1] -= 0.5 * shift;
        c.x[3 * i + 2] += 0.25 * shift;
      }
      const Field f1 = library(c, settings(mode, 0.5, 3));
      const Errors e = errors(f1, f0);
      // the shifted positions are rounded to the ulp of the shifted coordinates, ~1e-16 |shift|
      // (in metres), and pair distances of ~10 m change by that: forces follow at ~1e-17
      // |shift| relatively; a cell accepted on one side and opened on the other would show as
      // a change of ~1e-4 of one particle's force, 2e-6 in the RMS
      const double tol = 1e-16 * std::fabs(shift);
      std::printf("  %-6s shift %.1e: RMS rel. change %.2e, max %.2e (tolerance RMS %.1e)\n",
                  mode_name(mode), shift, e.rms, e.max, tol);
      CHECK_MSG(e.rms < tol, "%s shift %.3g: RMS %.3g", mode_name(mode), shift, e.rms);
    }
  }
}

// a subset of targets gets exactly the field it gets when all are evaluated (the fix evaluates
// each rank's own atoms), and the other entries are left untouched
void subset_of_targets()
{
  const Body b = random_ball(2000, 500.0, 17, true);
  for (Mode mode : {Mode::tree, Mode::fmm, Mode::direct}) {
    const Field all = library(b, settings(mode, 0.5, 3));
    std::vector<char> target(b.n(), 0);
    for (int i = 0; i < b.n(); i += 3) target[i] = 1;
    const Field part = library(b, settings(mode, 0.5, 3), target.data());
    int same = 0, untouched = 0, nt = 0;
    for (int i = 0; i < b.n(); ++i) {
      if (target[i]) {
        ++nt;
        same += std::memcmp(&all.a[3 * i], &part.a[3 * i], 3 * sizeof(double)) == 0 &&
                all.phi[i] == part.phi[i];
      } else {
        untouched += std::isnan(part.a[3 * i]) && std::isnan(part.phi[i]);
      }
    }
    std::printf("  %-6s %d targets of %d: %d bit for bit equal, %d others untouched\n",
                mode_name(mode), nt, b.n(), same, untouched);
    CHECK_MSG(same == nt, "%s: %d of %d", mode_name(mode), same, nt);
    CHECK_MSG(untouched == b.n() - nt, "%s: %d", mode_name(mode), untouched);
  }
}

// net force |sum m_i a_i| and torque |sum (x_i - X) x m_i a_i| relative to sum |m_i a_i| and
// sum |x_i - X| |m_i a_i|
void net_force_and_torque(const Body &b, const Field &f, double &force, double &torque)
{
  const rubble::gravity::MassBalance bal =
      rubble::gravity::mass_balance(b.n(), b.x.data(), b.m.data());
  double sums[6] = {0, 0, 0, 0, 0, 0}, fabs_sum = 0.0, tabs_sum = 0.0;
  rubble::gravity::balance_sums(bal, b.n(), b.x.data(), b.m.data(), f.a.data(), nullptr, sums);
  for (int i = 0; i < b.n(); ++i) {
    const double r[3] = {b.x[3 * i] - bal.com[0], b.x[3 * i + 1] - bal.com[1],
                         b.x[3 * i + 2] - bal.com[2]};
    fabs_sum += b.m[i] * norm3(&f.a[3 * i]);
    tabs_sum += b.m[i] * norm3(&f.a[3 * i]) * norm3(r);
  }
  force = norm3(sums) / fabs_sum;
  torque = norm3(sums + 3) / tabs_sum;
}

// The net force and torque: round-off for the direct sum (the pairs cancel), not for the tree
// (a cell acts on a particle through its expansion, not as the particle acts on the cell);
// remove_net_force_and_torque() brings tree and fmm to round-off, and changes the field's
// error against the direct sum by a negligible amount.
void net_force()
{
  const Body b = random_ball(4000, 500.0, 18, true);
  const Field ref = direct_sum(b);
  double f0, t0;
  net_force_and_torque(b, ref, f0, t0);
  std::printf("  exact sum: |sum m a| / sum |m a| = %.2e, torque %.2e\n", f0, t0);
  CHECK_MSG(f0 < 1e-14 && t0 < 1e-14, "exact sum: %.3g %.3g", f0, t0);
  for (Mode mode : {Mode::direct, Mode::tree, Mode::fmm}) {
    Field f = library(b, settings(mode, 0.5, 3));
    double fa, ta, fb, tb;
    net_force_and_torque(b, f, fa, ta);
    const Errors ea = errors(f, ref);
    rubble::gravity::remove_net_force_and_torque(b.n(), b.x.data(), b.m.data(), f.a.data());
    net_force_and_torque(b, f, fb, tb);
    const Errors eb = errors(f, ref);
    std::printf("  %-6s |sum m a| / sum |m a| = %.2e -> %.2e, torque %.2e -> %.2e; RMS rel. "
                "error %.4e -> %.4e, max %.3e -> %.3e\n",
                mode_name(mode), fa, fb, ta, tb, ea.rms, eb.rms, ea.max, eb.max);
    if (mode == Mode::direct) CHECK_MSG(fa < 1e-14 && ta < 1e-14, "direct: %.3g %.3g", fa, ta);
    CHECK_MSG(fb < 1e-14, "%s: net force after correction %.3g", mode_name(mode), fb);
    CHECK_MSG(tb < 1e-14, "%s: net torque after correction %.3g", mode_name(mode), tb);
    if (mode != Mode::direct)
      CHECK_MSG(std::fabs(eb.rms - ea.rms) < 0.01 * ea.rms, "%s: RMS error %.4g -> %.4g",
                mode_name(mode), ea.rms, eb.rms);
  }
}

const RubbleTest::Case cases[] = {
    {"exact_theta0", exact_theta0},
    {"error_falls_with_theta", error_falls_with_theta},
    {"error_falls_with_order", error_falls_with_order},
    {"rms_default_theta", rms_default_theta},
    {"uniform_ball_interior", uniform_ball_interior},
    {"fmm_against_direct", fmm_against_direct},
    {"translation_invariance", translation_invariance},
    {"subset_of_targets", subset_of_targets},
    {"net_force", net_force},
};

}    // namespace

int main(int argc, char **argv)
{
  return RubbleTest::run_cases(cases, argc, argv);
}
