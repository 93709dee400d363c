// Unit tests of the refresh of the USER-RUBBLE gravity library
// (src/USER-RUBBLE/rubble_gravity_refresh.h), without LAMMPS: the reuse of a stored field
// between refreshes (fix gravity/tree keywords every and tol) against known rigid motions, an
// exact O(N^2) direct sum written here (docs/model.md eq. (12)) and the exact energy. Run all
// cases with `test_gravity_refresh`, one with `test_gravity_refresh NAME` (ctest runs each case
// as gravity_refresh.NAME). Every case prints the figures it checks.

#include "check.h"
#include "rubble_gravity_refresh.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <functional>
#include <numeric>
#include <vector>

using rubble::gravity::Mode;
using rubble::gravity::Refresh;
using rubble::gravity::RefreshSettings;
using rubble::gravity::Reuse;
using rubble::gravity::SerialReduce;
using rubble::gravity::Settings;

namespace {

constexpr double G = 6.674e-11;
constexpr double PI = 3.14159265358979323846;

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
  // a direction uniform on the unit sphere
  void direction(double *u)
  {
    double r2;
    do {
      for (int d = 0; d < 3; ++d) u[d] = 2 * uniform() - 1;
      r2 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    } while (r2 > 1.0 || r2 < 1e-6);
    for (int d = 0; d < 3; ++d) u[d] /= std::sqrt(r2);
  }
};

struct Body {
  std::vector<double> x, m;
  int n() const { return static_cast<int>(m.size()); }
};

// n centres uniform in a ball of radius r, no two closer than dmin (spheres that do not
// overlap, as in a rubble pile), masses spread over a factor 27
Body random_ball(int n, double radius, double dmin, uint64_t seed)
{
  Rng rng(seed);
  Body b;
  while (b.n() < n) {
    double p[3] = {2 * rng.uniform() - 1, 2 * rng.uniform() - 1, 2 * rng.uniform() - 1};
    if (p[0] * p[0] + p[1] * p[1] + p[2] * p[2] > 1.0) continue;
    for (double &c : p) c *= radius;
    bool clear = true;
    for (int j = 0; j < b.n() && clear; ++j) {
      const double *q = &b.x[3 * j];
      clear = (p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) +
                  (p[2] - q[2]) * (p[2] - q[2]) >=
              dmin * dmin;
    }
    if (!clear) continue;
    b.x.insert(b.x.end(), p, p + 3);
    const double s = 1.0 + 2.0 * rng.uniform();
    b.m.push_back(1.0e6 * s * s * s);
  }
  return b;
}

// the exact field and energy U = (1/2) sum m phi by the double sum (long double accumulation)
struct Exact {
  std::vector<double> a, phi;
  double U = 0.0;
};
Exact exact(const std::vector<double> &x, const std::vector<double> &m)
{
  const int n = static_cast<int>(m.size());
  Exact f;
  f.a.assign(3 * (size_t) n, 0.0);
  f.phi.assign(n, 0.0);
  long double U = 0;
  for (int i = 0; i < n; ++i) {
    long double ax = 0, ay = 0, az = 0, ph = 0;
    for (int j = 0; j < n; ++j) {
      if (j == i) continue;
      const long double dx = x[3 * j] - x[3 * i], dy = x[3 * j + 1] - x[3 * i + 1],
                        dz = x[3 * j + 2] - x[3 * i + 2];
      const long double r = std::sqrt(dx * dx + dy * dy + dz * dz);
      const long double mr3 = m[j] / (r * r * r);
      ax += mr3 * dx;
      ay += mr3 * dy;
      az += mr3 * dz;
      ph -= m[j] / r;
    }
    f.a[3 * i] = G * (double) ax;
    f.a[3 * i + 1] = G * (double) ay;
    f.a[3 * i + 2] = G * (double) az;
    f.phi[i] = G * (double) ph;
    U += 0.5L * m[i] * G * ph;
  }
  f.U = (double) U;
  return f;
}

Settings settings(Mode mode, double theta = 0.5)
{
  Settings s;
  s.G = G;
  s.mode = mode;
  s.theta = theta;
  return s;
}

RefreshSettings reuse_settings(double tol, double movers = 0.005, bool momentum = true)
{
  RefreshSettings r;
  r.tol = tol;
  r.movers = movers;
  r.momentum = momentum;
  return r;
}

const char *mode_name(Mode m)
{
  return m == Mode::tree ? "tree" : (m == Mode::fmm ? "fmm" : "direct");
}

// rotation matrix (row-major) by the angle about the axis (Rodrigues)
void rotation(const double *axis, double angle, double *R)
{
  const double n = std::sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
  const double u[3] = {axis[0] / n, axis[1] / n, axis[2] / n};
  const double c = std::cos(angle), s = std::sin(angle), t = 1.0 - c;
  const double Rm[9] = {
      c + t * u[0] * u[0],        t * u[0] * u[1] - s * u[2], t * u[0] * u[2] + s * u[1],
      t * u[0] * u[1] + s * u[2], c + t * u[1] * u[1],        t * u[1] * u[2] - s * u[0],
      t * u[0] * u[2] - s * u[1], t * u[1] * u[2] + s * u[0], c + t * u[2] * u[2]};
  std::copy(Rm, Rm + 9, R);
}

void apply(const double *R, const double *v, double *out)
{
  for (int d = 0; d < 3; ++d) out[d] = R[3 * d] * v[0] + R[3 * d + 1] * v[1] + R[3 * d + 2] * v[2];
}

double norm3(const double *v)
{
  return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

double rms3(const std::vector<double> &a)
{
  double s = 0.0;
  for (double v : a) s += v * v;
  return std::sqrt(s / (a.size() / 3));
}

// The particles as one process holds them between refreshes: in its own order (a permutation
// of the stored one), with positions x (now) and masses m. Every reuse test goes through this,
// so the stored indices are exercised.
struct Local {
  std::vector<int> idx;            // stored index of local particle k
  std::vector<double> x, m;        // its position now and its mass
  std::vector<double> acc, phi;    // the field the library writes
  int n() const { return static_cast<int>(idx.size()); }
};

// the stored body moved by x -> R x + t, with extra displacements disp (3 per stored particle,
// added before the motion; may be empty), in a shuffled local order
Local moved(const Body &b, const double *R, const double *t, const std::vector<double> &disp,
            uint64_t seed)
{
  Local l;
  l.idx.resize(b.n());
  std::iota(l.idx.begin(), l.idx.end(), 0);
  Rng rng(seed);
  for (int k = b.n() - 1; k > 0; --k)
    std::swap(l.idx[k], l.idx[static_cast<int>(rng.uniform() * (k + 1))]);
  for (int k = 0; k < b.n(); ++k) {
    const int s = l.idx[k];
    double p[3] = {b.x[3 * s], b.x[3 * s + 1], b.x[3 * s + 2]}, q[3];
    if (!disp.empty())
      for (int d = 0; d < 3; ++d) p[d] += disp[3 * s + d];
    apply(R, p, q);
    for (int d = 0; d < 3; ++d) l.x.push_back(q[d] + t[d]);
    l.m.push_back(b.m[s]);
  }
  l.acc.assign(3 * (size_t) b.n(), 0.0);
  l.phi.assign(b.n(), 0.0);
  return l;
}

Reuse reuse(Refresh &r, Local &l, long long steps = 1)
{
  SerialReduce serial;
  return r.reuse(l.n(), l.idx.data(), l.x.data(), l.m.data(), steps, l.acc.data(), l.phi.data(),
                 serial);
}

// a Refresh that has evaluated and kept the field of b
struct Kept {
  Refresh r;
  std::vector<double> acc, phi;
  Kept(const Body &b, const Settings &s, const RefreshSettings &rs) : r(s, rs)
  {
    acc.assign(3 * (size_t) b.n(), 0.0);
    phi.assign(b.n(), 0.0);
    SerialReduce serial;
    r.refresh(b.n(), b.x.data(), b.m.data(), nullptr, acc.data(), phi.data(), true, serial);
  }
};

// largest |a - ref| over the RMS of ref, both in local order against a field in local order
double max_diff(const std::vector<double> &a, const std::vector<double> &ref)
{
  double mx = 0.0;
  for (size_t k = 0; k < a.size() / 3; ++k) {
    const double d[3] = {a[3 * k] - ref[3 * k], a[3 * k + 1] - ref[3 * k + 1],
                         a[3 * k + 2] - ref[3 * k + 2]};
    mx = std::max(mx, norm3(d));
  }
  return mx / rms3(ref);
}

// RMS of |a - ref| over the RMS of ref
double rms_diff(const std::vector<double> &a, const std::vector<double> &ref)
{
  std::vector<double> d(a.size());
  for (size_t i = 0; i < a.size(); ++i) d[i] = a[i] - ref[i];
  return rms3(d) / rms3(ref);
}

// net force |sum m a| over sum |m a|, torque about the centre of mass over sum |r| |m a|
void net(const std::vector<double> &x, const std::vector<double> &m, const std::vector<double> &a,
         double &force, double &torque)
{
  const int n = static_cast<int>(m.size());
  double M = 0.0, c[3] = {0, 0, 0};
  for (int i = 0; i < n; ++i) {
    M += m[i];
    for (int d = 0; d < 3; ++d) c[d] += m[i] * x[3 * i + d];
  }
  for (double &v : c) v /= M;
  double F[3] = {0, 0, 0}, T[3] = {0, 0, 0}, fs = 0.0, ts = 0.0;
  for (int i = 0; i < n; ++i) {
    const double f[3] = {m[i] * a[3 * i], m[i] * a[3 * i + 1], m[i] * a[3 * i + 2]};
    const double r[3] = {x[3 * i] - c[0], x[3 * i + 1] - c[1], x[3 * i + 2] - c[2]};
    for (int d = 0; d < 3; ++d) F[d] += f[d];
    T[0] += r[1] * f[2] - r[2] * f[1];
    T[1] += r[2] * f[0] - r[0] * f[2];
    T[2] += r[0] * f[1] - r[1] * f[0];
    fs += norm3(f);
    ts += norm3(f) * norm3(r);
  }
  force = norm3(F) / fs;
  torque = norm3(T) / ts;
}

// the body's mass M, centre of mass c and size L = sqrt(5/3) r_rms (the error estimate's)
struct MassSize {
  double M = 0.0, c[3] = {0, 0, 0}, L = 0.0;
};
MassSize mass_size(const Body &b)
{
  MassSize ms;
  double r2 = 0.0;
  for (int i = 0; i < b.n(); ++i) {
    ms.M += b.m[i];
    for (int d = 0; d < 3; ++d) ms.c[d] += b.m[i] * b.x[3 * i + d];
  }
  for (double &v : ms.c) v /= ms.M;
  for (int i = 0; i < b.n(); ++i)
    for (int d = 0; d < 3; ++d)
      r2 += b.m[i] * (b.x[3 * i + d] - ms.c[d]) * (b.x[3 * i + d] - ms.c[d]);
  ms.L = std::sqrt(5.0 / 3.0 * r2 / ms.M);
  return ms;
}

// random offsets of every particle, |offset_i| uniform in [0, amp max(|x_i - c|, L)] about the
// centre of mass c, with L = sqrt(5/3) r_rms (the size of the error estimate)
std::vector<double> offsets(const Body &b, double amp, uint64_t seed)
{
  const MassSize ms = mass_size(b);
  const double *c = ms.c, L = ms.L;
  Rng rng(seed);
  std::vector<double> o(3 * (size_t) b.n());
  for (int i = 0; i < b.n(); ++i) {
    const double r[3] = {b.x[3 * i] - c[0], b.x[3 * i + 1] - c[1], b.x[3 * i + 2] - c[2]};
    double u[3];
    rng.direction(u);
    const double len = amp * std::max(norm3(r), L) * rng.uniform();
    for (int d = 0; d < 3; ++d) o[3 * i + d] = len * u[d];
  }
  return o;
}

const double AXIS[3] = {0.3, -0.5, 0.8};
const double SHIFT[3] = {1234.5, -987.25, 55.5};

// ---- the cases ------------------------------------------------------------------------------

// best_rotation() recovers a known rotation from exactly turned offsets to round-off, for small
// angles, half turns and flat bodies, and with noisy offsets it is the least-squares optimum
void best_rotation()
{
  const Body b = random_ball(400, 100.0, 5.0, 21);
  double c[3] = {0, 0, 0}, M = 0.0;
  for (int i = 0; i < b.n(); ++i) {
    M += b.m[i];
    for (int d = 0; d < 3; ++d) c[d] += b.m[i] * b.x[3 * i + d];
  }
  for (double &v : c) v /= M;
  auto H_of = [&](const std::vector<double> &p, const std::vector<double> &q, double *H) {
    std::fill(H, H + 9, 0.0);
    for (int i = 0; i < b.n(); ++i)
      for (int a = 0; a < 3; ++a)
        for (int k = 0; k < 3; ++k) H[3 * a + k] += b.m[i] * p[3 * i + a] * q[3 * i + k];
  };
  const double axes[][3] = {{1, 2, 3}, {0.3, 0.4, 0.87}, {-1, 0.2, 0.5}, {0, 0, 1}, {1, 1, 0}};
  const double angles[] = {1e-7, 0.7, PI / 2, 2.5, PI - 1e-7, PI};
  for (bool flat : {false, true}) {
    std::vector<double> p(3 * (size_t) b.n()), q(p.size());
    for (int i = 0; i < b.n(); ++i)
      for (int d = 0; d < 3; ++d) p[3 * i + d] = (flat && d == 2) ? 0.0 : b.x[3 * i + d] - c[d];
    double worst = 0.0, worst_orth = 0.0;
    for (const auto &axis : axes)
      for (double angle : angles) {
        double Rt[9], R[9], H[9];
        rotation(axis, angle, Rt);
        for (int i = 0; i < b.n(); ++i) apply(Rt, &p[3 * i], &q[3 * i]);
        H_of(p, q, H);
        rubble::gravity::best_rotation(H, R);
        double err = 0.0, orth = 0.0;
        for (int k = 0; k < 9; ++k) err = std::max(err, std::fabs(R[k] - Rt[k]));
        for (int a = 0; a < 3; ++a)
          for (int k = 0; k < 3; ++k) {
            double dot = 0.0;
            for (int d = 0; d < 3; ++d) dot += R[3 * d + a] * R[3 * d + k];
            orth = std::max(orth, std::fabs(dot - (a == k ? 1.0 : 0.0)));
          }
        const double det = R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6]) +
                           R[2] * (R[3] * R[7] - R[4] * R[6]);
        CHECK_MSG(err < 1e-13, "%s axis (%g %g %g) angle %.10g: |R - R_true| = %.3g",
                  flat ? "flat" : "ball", axis[0], axis[1], axis[2], angle, err);
        CHECK_MSG(det > 0.0, "det %.17g", det);
        worst = std::max(worst, err);
        worst_orth = std::max(worst_orth, orth);
      }
    std::printf("  %s body, %zu rotations (angles 1e-7 .. pi): largest |R - R_true| = %.2e, "
                "|R^T R - 1| = %.2e\n",
                flat ? "flat" : "3-d", sizeof(axes) / sizeof(axes[0]) * 6, worst, worst_orth);
    CHECK_MSG(worst_orth < 1e-14, "orthogonality %.3g", worst_orth);

    // noisy offsets (5% of the radius): no nearby rotation fits better
    Rng rng(22);
    double Rt[9], R[9], H[9];
    rotation(axes[1], 0.7, Rt);
    for (int i = 0; i < b.n(); ++i) {
      apply(Rt, &p[3 * i], &q[3 * i]);
      for (int d = 0; d < 3; ++d) q[3 * i + d] += 5.0 * (2 * rng.uniform() - 1);
    }
    H_of(p, q, H);
    rubble::gravity::best_rotation(H, R);
    auto J = [&](const double *Rm) {
      double s = 0.0;
      for (int i = 0; i < b.n(); ++i) {
        double rp[3];
        apply(Rm, &p[3 * i], rp);
        for (int d = 0; d < 3; ++d) s += b.m[i] * (rp[d] - q[3 * i + d]) * (rp[d] - q[3 * i + d]);
      }
      return s;
    };
    const double J0 = J(R);
    double least_gain = 1e300;
    for (int d = 0; d < 3; ++d)
      for (double sgn : {-1.0, 1.0}) {
        const double ax[3] = {d == 0 ? 1.0 : 0.0, d == 1 ? 1.0 : 0.0, d == 2 ? 1.0 : 0.0};
        double dR[9], R2[9];
        rotation(ax, sgn * 1e-4, dR);
        for (int a = 0; a < 3; ++a)
          for (int k = 0; k < 3; ++k) {
            R2[3 * a + k] = 0.0;
            for (int l = 0; l < 3; ++l) R2[3 * a + k] += dR[3 * a + l] * R[3 * l + k];
          }
        least_gain = std::min(least_gain, J(R2) / J0 - 1.0);
      }
    std::printf("  noisy offsets: J(R) / J(R_true) = %.6f, smallest J(turned by 1e-4) / J(R) - 1 "
                "= %.2e\n",
                J0 / J(Rt), least_gain);
    CHECK_MSG(J0 <= J(Rt), "the true rotation fits the noisy offsets better: %.17g > %.17g", J0,
              J(Rt));
    CHECK_MSG(least_gain > 0.0, "a turn by 1e-4 fits better: %.3g", least_gain);
  }
}

// a body moved rigidly: the fit finds the rotation and translation to round-off, nobody is a
// mover, the estimate is round-off, and the reused field is the stored one turned by R, which
// in mode direct is the fresh exact field at the new positions; the energy does not change
void rigid_motion()
{
  const Body b = random_ball(1200, 500.0, 20.0, 31);
  double Rt[9];
  rotation(AXIS, 1.1, Rt);
  for (Mode mode : {Mode::direct, Mode::tree, Mode::fmm}) {
    Kept k(b, settings(mode), reuse_settings(1e-4));
    Local l = moved(b, Rt, SHIFT, {}, 32);
    const Reuse u = reuse(k.r, l);
    const rubble::gravity::RigidFit &fit = k.r.fit();
    double rerr = 0.0, terr = 0.0, RX0[3];
    for (int i = 0; i < 9; ++i) rerr = std::max(rerr, std::fabs(fit.R[i] - Rt[i]));
    apply(Rt, fit.X0, RX0);
    for (int d = 0; d < 3; ++d) terr = std::max(terr, std::fabs(fit.X[d] - RX0[d] - SHIFT[d]));
    // the stored field turned by the true rotation, in local order
    std::vector<double> turned(l.acc.size()), phi0(l.phi.size());
    for (int j = 0; j < l.n(); ++j) {
      apply(Rt, &k.acc[3 * (size_t) l.idx[j]], &turned[3 * (size_t) j]);
      phi0[j] = k.phi[l.idx[j]];
    }
    const double dturn = max_diff(l.acc, turned);
    const bool same_phi = l.phi == phi0;
    std::printf("  %-6s ok %d movers %d estimate %.2e: |R - R_true| %.2e, |X - (R X0 + t)| %.2e m"
                ", field against the turned stored one %.2e (max over RMS), U change %.2e J\n",
                mode_name(mode), u.ok, u.movers, u.estimate, rerr, terr, dturn, u.denergy);
    CHECK_MSG(u.ok && u.movers == 0, "ok %d movers %d", u.ok, u.movers);
    CHECK_MSG(u.estimate < 1e-12, "estimate %.3g", u.estimate);
    CHECK_MSG(rerr < 1e-13, "rotation %.3g", rerr);
    CHECK_MSG(terr < 1e-9, "translation %.3g m", terr);
    CHECK_MSG(dturn < 1e-12, "field %.3g", dturn);
    CHECK_MSG(same_phi, "the potential is not the stored one");
    if (mode == Mode::direct) {
      const Exact ex = exact(l.x, l.m);
      const double d = max_diff(l.acc, ex.a);
      std::printf("         against a fresh exact sum at the new positions: %.2e; U %.6e J\n", d,
                  ex.U);
      CHECK_MSG(d < 1e-12, "against the exact sum %.3g", d);
      CHECK_MSG(std::fabs(u.denergy) < 1e-12 * std::fabs(ex.U), "energy change %.3g of U %.3g",
                u.denergy, ex.U);
    }
  }
}

// A rigidly moved body with four particles knocked far off the motion ("debris"): they are the
// movers, summed afresh, and everybody's field is corrected for them as sources. In mode direct
// every reused field then equals a fresh exact sum at the new positions, and the energy change
// is the exact one; in mode tree the movers' walk of the stored tree errs like the tree.
void movers_exact()
{
  const Body b = random_ball(1200, 500.0, 20.0, 41);
  const Exact ex0 = exact(b.x, b.m);
  double Rt[9];
  rotation(AXIS, 0.4, Rt);
  std::vector<double> disp(3 * (size_t) b.n(), 0.0);
  const int debris[4] = {3, 100, 577, 1111};
  Rng rng(42);
  for (int s : debris) {
    double u[3];
    rng.direction(u);
    for (int d = 0; d < 3; ++d) disp[3 * s + d] = 60.0 * u[d];
  }
  for (Mode mode : {Mode::direct, Mode::tree}) {
    Kept k(b, settings(mode), reuse_settings(1e-4, 0.01));
    Local l = moved(b, Rt, SHIFT, disp, 43);
    const Reuse u = reuse(k.r, l);
    const Exact ex = exact(l.x, l.m);
    const double dmax = max_diff(l.acc, ex.a), drms = rms_diff(l.acc, ex.a);
    double dphi = 0.0, dmover = 0.0;
    for (int j = 0; j < l.n(); ++j) {
      dphi = std::max(dphi, std::fabs(l.phi[j] - ex.phi[j]) / std::fabs(ex.phi[j]));
      for (int s : debris)
        if (l.idx[j] == s) {
          const double d[3] = {l.acc[3 * j] - ex.a[3 * j], l.acc[3 * j + 1] - ex.a[3 * j + 1],
                               l.acc[3 * j + 2] - ex.a[3 * j + 2]};
          dmover = std::max(dmover, norm3(d) / norm3(&ex.a[3 * j]));
        }
    }
    // without the corrections: the stored field turned, for comparison
    std::vector<double> turned(l.acc.size());
    for (int j = 0; j < l.n(); ++j)
      apply(Rt, &k.acc[3 * (size_t) l.idx[j]], &turned[3 * (size_t) j]);
    const double dU = u.denergy - (ex.U - ex0.U);
    std::printf("  %-6s ok %d movers %d estimate %.2e: field against the exact sum max %.2e RMS "
                "%.2e (movers' own %.2e; the turned stored field alone: max %.2e), potential "
                "%.2e, energy change %.6e J against exact %.6e J\n",
                mode_name(mode), u.ok, u.movers, u.estimate, dmax, drms, dmover,
                max_diff(turned, ex.a), dphi, u.denergy, ex.U - ex0.U);
    CHECK_MSG(u.ok && u.movers == 4, "ok %d movers %d", u.ok, u.movers);
    CHECK_MSG(u.estimate < 1e-12, "estimate %.3g", u.estimate);
    if (mode == Mode::direct) {
      CHECK_MSG(dmax < 1e-12, "direct: %.3g", dmax);
      CHECK_MSG(dphi < 1e-12, "direct potential: %.3g", dphi);
      CHECK_MSG(std::fabs(dU) < 1e-12 * std::fabs(ex.U), "energy change off by %.3g J", dU);
    } else {
      CHECK_MSG(drms < 2e-3 && dmover < 1e-2, "tree: RMS %.3g, movers %.3g", drms, dmover);
    }
  }
}

// RefreshSettings::cut: a mover's correction of a particle's field is left out only where it
// is bounded below cut tol G M / L^2 / (number of movers), so the field differs from the one with
// every correction (cut 0) by at most cut tol G M / L^2 on any particle. A ball of 4,000 at rest
// with small offsets everywhere (below the tolerance: no movers) and 25 rattlers moved by 2 m
// (movers), mode direct (no balance, so the difference is the left-out corrections alone): the
// difference is within the bound and not zero, and with cut 0 the field is the exact scheme's.
void movers_cut()
{
  const Body b = random_ball(4000, 500.0, 8.0, 51);
  const double tol = 1e-3, cut = 1.0;
  std::vector<double> disp = offsets(b, 0.3 * tol, 52);
  Rng rng(53);
  int nmov = 0;
  for (int s = 7; s < b.n(); s += b.n() / 24, ++nmov) {
    double u[3];
    rng.direction(u);
    for (int d = 0; d < 3; ++d) disp[3 * s + d] = 2.0 * u[d];
  }
  const MassSize ms = mass_size(b);
  const double bound = cut * tol * G * ms.M / (ms.L * ms.L);
  double Rt[9];
  rotation(AXIS, 0.2, Rt);
  RefreshSettings all = reuse_settings(tol, 0.01), some = all;
  some.cut = cut;
  Kept k0(b, settings(Mode::direct), all), k1(b, settings(Mode::direct), some);
  Local l0 = moved(b, Rt, SHIFT, disp, 54), l1 = moved(b, Rt, SHIFT, disp, 54);
  const Reuse u0 = reuse(k0.r, l0), u1 = reuse(k1.r, l1);
  double dmax = 0.0;
  for (int j = 0; j < l0.n(); ++j) {
    const double d[3] = {l1.acc[3 * j] - l0.acc[3 * j], l1.acc[3 * j + 1] - l0.acc[3 * j + 1],
                         l1.acc[3 * j + 2] - l0.acc[3 * j + 2]};
    dmax = std::max(dmax, norm3(d));
  }
  std::printf("  movers %d / %d: largest change of a field by the cut %.3e = %.3f of the bound "
              "cut tol G M / L^2 = %.3e (the RMS field %.3e)\n",
              u0.movers, u1.movers, dmax, dmax / bound, bound, rms3(l0.acc));
  CHECK_MSG(u0.ok && u1.ok && u0.movers == nmov && u1.movers == nmov, "ok %d %d movers %d %d",
            u0.ok, u1.ok, u0.movers, u1.movers);
  CHECK_MSG(dmax <= bound && dmax > 1e-6 * bound, "change %.3g against the bound %.3g", dmax,
            bound);
}

// A rigidly moved body that has also been stretched a little, as a spinning rubble pile
// elongates: x - c -> (1 + eps S)(x - c) with S = 1.5 u u^T - 0.5 (volume kept, largest
// stretch eps along u), eps = tol / 2, so that every particle is off the rigid motion by at
// most half the tolerance (delta_i / max(d_i, L) <= eps |S|). Nobody is a mover, the reported
// estimate is the largest offset from the fitted motion (recomputed here), and the reused field
// differs from the fresh exact field by less than tol (RMS over RMS), to first order in the
// stretch (half the stretch, half the error). Mode direct, so the scheme's error is all there
// is. (Independent random offsets of neighbours are not what the estimate covers: the tidal
// field of a near neighbour then adds its own offset's error, a few times the estimate.)
void stretch_within_tol()
{
  const double tol = 1e-4;
  const Body b = random_ball(1200, 500.0, 20.0, 51);
  double Rt[9];
  rotation(AXIS, 2.0, Rt);
  const MassSize ms = mass_size(b);
  const double *c = ms.c, L = ms.L;
  const double u[3] = {0.48, 0.6, 0.64};    // unit vector
  double err[2];
  for (int pass = 0; pass < 2; ++pass) {
    const double eps = pass == 0 ? 0.5 * tol : 0.25 * tol;
    std::vector<double> disp(3 * (size_t) b.n());
    for (int i = 0; i < b.n(); ++i) {
      const double r[3] = {b.x[3 * i] - c[0], b.x[3 * i + 1] - c[1], b.x[3 * i + 2] - c[2]};
      const double ur = u[0] * r[0] + u[1] * r[1] + u[2] * r[2];
      for (int d = 0; d < 3; ++d) disp[3 * i + d] = eps * (1.5 * u[d] * ur - 0.5 * r[d]);
    }
    Kept k(b, settings(Mode::direct), reuse_settings(tol));
    Local l = moved(b, Rt, SHIFT, disp, 53);
    const Reuse ru = reuse(k.r, l);
    const Exact ex = exact(l.x, l.m);
    err[pass] = rms_diff(l.acc, ex.a);
    // the estimate recomputed from the fitted motion: e_i = |y_i - x0_i| / max(|x_i - X|, L)
    const rubble::gravity::RigidFit &fit = k.r.fit();
    double emax = 0.0;
    for (int j = 0; j < l.n(); ++j) {
      const double q[3] = {l.x[3 * j] - fit.X[0], l.x[3 * j + 1] - fit.X[1],
                           l.x[3 * j + 2] - fit.X[2]};
      const double *x0 = &b.x[3 * (size_t) l.idx[j]];
      double dd[3];
      for (int d = 0; d < 3; ++d)
        dd[d] = fit.X0[d] + fit.R[d] * q[0] + fit.R[3 + d] * q[1] + fit.R[6 + d] * q[2] - x0[d];
      emax = std::max(emax, norm3(dd) / std::max(norm3(q), L));
    }
    std::printf("  stretch %.2g: ok %d movers %d, estimate %.4e (recomputed %.4e); field error "
                "against the exact sum: RMS %.3e = %.2f tol\n",
                eps, ru.ok, ru.movers, ru.estimate, emax, err[pass], err[pass] / tol);
    CHECK_MSG(ru.ok && ru.movers == 0, "ok %d movers %d", ru.ok, ru.movers);
    CHECK_MSG(std::fabs(ru.estimate - emax) < 1e-9 * emax, "estimate %.17g vs %.17g", ru.estimate,
              emax);
    CHECK_MSG(ru.estimate <= eps * (1 + 1e-6) && ru.estimate > 0.5 * eps, "estimate %.3g",
              ru.estimate);
    CHECK_MSG(err[pass] < tol, "RMS error %.3g above tol %.3g", err[pass], tol);
  }
  std::printf("  error ratio at a stretch x2: %.3f (first order: 2)\n", err[0] / err[1]);
  CHECK_MSG(err[0] / err[1] > 1.9 && err[0] / err[1] < 2.1, "ratio %.3g", err[0] / err[1]);
}

// With momentum yes the applied field has no net force and no torque about the centre of mass
// to round-off: after the refresh, on a quiet reuse step (offsets below tol, no movers) and on
// a step with movers; with momentum no the quiet step keeps the tree's net force and torque.
void momentum_balance()
{
  const Body b = random_ball(1200, 500.0, 20.0, 61);
  double Rt[9];
  rotation(AXIS, 0.9, Rt);
  std::vector<double> quiet = offsets(b, 2e-4, 62), debris = quiet;
  for (int s : {10, 20, 30}) debris[3 * s] += 50.0;
  for (Mode mode : {Mode::tree, Mode::fmm})
    for (bool mom : {true, false}) {
      Kept k(b, settings(mode), reuse_settings(1e-3, 0.01, mom));
      double f0, t0;
      net(b.x, b.m, k.acc, f0, t0);
      Local lq = moved(b, Rt, SHIFT, quiet, 63);
      const Reuse uq = reuse(k.r, lq);
      double fq, tq;
      net(lq.x, lq.m, lq.acc, fq, tq);
      Kept k2(b, settings(mode), reuse_settings(1e-3, 0.01, mom));
      Local lm = moved(b, Rt, SHIFT, debris, 64);
      const Reuse um = reuse(k2.r, lm);
      double fm, tm;
      net(lm.x, lm.m, lm.acc, fm, tm);
      std::printf("  %-4s momentum %-3s: net force / torque after the refresh %.1e / %.1e, "
                  "quiet step (movers %d) %.1e / %.1e, with movers (%d) %.1e / %.1e\n",
                  mode_name(mode), mom ? "yes" : "no", f0, t0, uq.movers, fq, tq, um.movers, fm,
                  tm);
      CHECK_MSG(uq.ok && uq.movers == 0 && um.ok && um.movers == 3, "quiet %d/%d, movers %d/%d",
                uq.ok, uq.movers, um.ok, um.movers);
      if (mom) {
        CHECK_MSG(f0 < 1e-14 && t0 < 1e-14, "refresh: %.3g %.3g", f0, t0);
        CHECK_MSG(fq < 1e-14 && tq < 1e-14, "quiet: %.3g %.3g", fq, tq);
        CHECK_MSG(fm < 1e-14 && tm < 1e-14, "movers: %.3g %.3g", fm, tm);
      } else {
        CHECK_MSG(fq > 1e-9 && tq > 1e-9, "without the balance: %.3g %.3g", fq, tq);
      }
    }
}

// When the field must be recomputed: every_max steps after the refresh, more movers than the
// fraction `movers`, a particle the refresh did not see, a changed count, no field kept
void decisions()
{
  const Body b = random_ball(1200, 500.0, 20.0, 71);
  double Rt[9];
  rotation(AXIS, 0.3, Rt);
  std::vector<double> disp(3 * (size_t) b.n(), 0.0);
  // 8 debris particles, 3 m off the motion in opposite pairs, so that they do not drag the
  // fit of the body by more than tol before they are left out of it
  for (int s = 0; s < 8; ++s) disp[3 * (s * 97)] += (s % 2 ? -3.0 : 3.0);
  RefreshSettings rs = reuse_settings(1e-4);
  rs.every_max = 50;
  {
    Kept k(b, settings(Mode::tree), rs);
    Local l = moved(b, Rt, SHIFT, {}, 72);
    const bool at49 = reuse(k.r, l, 49).ok, at50 = reuse(k.r, l, 50).ok;
    std::printf("  every_max 50: reuse at step 49 %d, at step 50 %d\n", at49, at50);
    CHECK_MSG(at49 && !at50, "%d %d", at49, at50);
    Local unknown = l;
    unknown.idx[5] = -1;
    Local fewer = l;
    fewer.idx.pop_back();
    fewer.m.pop_back();
    fewer.x.resize(3 * fewer.idx.size());
    const bool u1 = reuse(k.r, unknown).ok, u2 = reuse(k.r, fewer).ok;
    std::printf("  an unknown particle: %d, one particle fewer: %d\n", u1, u2);
    CHECK_MSG(!u1 && !u2, "%d %d", u1, u2);
  }
  for (double frac : {0.005, 0.01}) {    // 6 or 12 of 1200 movers allowed
    rs.movers = frac;
    Kept k(b, settings(Mode::tree), rs);
    Local l = moved(b, Rt, SHIFT, disp, 73);
    const Reuse u = reuse(k.r, l);
    std::printf("  8 movers, fraction %.3f allowed: ok %d (movers %d)\n", frac, u.ok, u.movers);
    CHECK_MSG(u.ok == (frac > 0.0067), "fraction %.3g: ok %d", frac, u.ok);
    if (u.ok) CHECK_MSG(u.movers == 8, "movers %d", u.movers);
  }
  {
    Refresh r(settings(Mode::tree), rs);
    std::vector<double> acc(3 * (size_t) b.n()), phi(b.n());
    SerialReduce serial;
    r.refresh(b.n(), b.x.data(), b.m.data(), nullptr, acc.data(), phi.data(), false, serial);
    Local l = moved(b, Rt, SHIFT, {}, 74);
    double de = 0.0;
    const bool f = r.frozen(l.n(), l.idx.data(), l.x.data(), l.m.data(), l.acc.data(), l.phi.data(),
                            de, serial);
    const bool u = reuse(r, l).ok;
    std::printf("  no field kept: frozen %d, reuse %d\n", f, u);
    CHECK_MSG(!f && !u && !r.kept(), "%d %d", f, u);
  }
}

// The fixed-interval reuse (keyword every): the stored field as it is, and the energy
// U(x0) - sum m a(x0).(x - x0), right to first order: its error against the exact energy
// change falls as the square of the displacement.
void frozen_energy()
{
  const Body b = random_ball(1200, 500.0, 20.0, 81);
  const Exact ex0 = exact(b.x, b.m);
  Kept k(b, settings(Mode::direct), reuse_settings(0.0));
  Rng rng(82);
  std::vector<double> u(3 * (size_t) b.n());
  for (int i = 0; i < b.n(); ++i) rng.direction(&u[3 * i]);
  const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, zero[3] = {0, 0, 0};
  double err[2], dU[2];
  for (int pass = 0; pass < 2; ++pass) {
    const double delta = pass == 0 ? 0.2 : 0.1;    // metres, against spacings >= 20 m
    std::vector<double> disp(u);
    for (double &v : disp) v *= delta;
    Local l = moved(b, I, zero, disp, 83);
    SerialReduce serial;
    double de = 0.0;
    const bool ok = k.r.frozen(l.n(), l.idx.data(), l.x.data(), l.m.data(), l.acc.data(),
                               l.phi.data(), de, serial);
    bool same = ok;
    for (int j = 0; j < l.n() && same; ++j)
      same = std::memcmp(&l.acc[3 * j], &k.acc[3 * (size_t) l.idx[j]], 3 * sizeof(double)) == 0 &&
             l.phi[j] == k.phi[l.idx[j]];
    const Exact ex = exact(l.x, l.m);
    dU[pass] = ex.U - ex0.U;
    err[pass] = std::fabs(de - dU[pass]);
    std::printf("  displacements %.2f m: ok %d, field the stored one %d; energy change %.6e J, "
                "exact %.6e J, difference %.3e J\n",
                delta, ok, same, de, dU[pass], err[pass]);
    CHECK_MSG(ok && same, "ok %d same %d", ok, same);
    CHECK_MSG(err[pass] < 0.05 * std::fabs(dU[pass]), "first order off: %.3g of %.3g", err[pass],
              dU[pass]);
  }
  std::printf("  energy error ratio at displacements x2: %.2f (second order: 4)\n",
              err[0] / err[1]);
  CHECK_MSG(err[0] / err[1] > 3.5 && err[0] / err[1] < 4.5, "ratio %.3g", err[0] / err[1]);
}

// The walk of the stored tree for the movers (Tree::evaluate_points), against exact sums that
// leave the skipped particle out: exact in mode direct and at theta = 0, the tree's error at
// theta = 0.5 (RMS within 3e-3, as tests/test_gravity_refresh.py holds it through the fix), and far
// outside the body, where one cell holds every particle, the skipped particle's term is taken out
// of the expansion (its mass is ~1/1200 of the body's, so leaving it in would err by ~1e-3).
void points_walk()
{
  const Body b = random_ball(1200, 500.0, 20.0, 91);
  Rng rng(92);
  const int nq = 240, nnear = 200;
  std::vector<double> xq(3 * nq);
  std::vector<int> skip(nq);
  for (int q = 0; q < nq; ++q) {
    skip[q] = static_cast<int>(rng.uniform() * b.n());
    double u[3];
    rng.direction(u);
    // near its own particle for the first nnear points, 5 km from the body for the rest
    for (int d = 0; d < 3; ++d)
      xq[3 * q + d] = q < nnear ? b.x[3 * skip[q] + d] + 5.0 * u[d] : 5000.0 * u[d];
  }
  // the exact field at the points without their skipped particle
  std::vector<double> ref(3 * nq);
  for (int q = 0; q < nq; ++q) {
    long double a[3] = {0, 0, 0};
    for (int j = 0; j < b.n(); ++j) {
      if (j == skip[q]) continue;
      long double d[3], r2 = 0;
      for (int c = 0; c < 3; ++c) {
        d[c] = b.x[3 * j + c] - xq[3 * q + c];
        r2 += d[c] * d[c];
      }
      const long double r = std::sqrt(r2);
      for (int c = 0; c < 3; ++c) a[c] += b.m[j] * d[c] / (r2 * r);
    }
    for (int c = 0; c < 3; ++c) ref[3 * q + c] = G * (double) a[c];
  }
  struct Run {
    Mode mode;
    double theta, tol_near, tol_far;
  };
  for (const Run &run : {Run{Mode::direct, 0.5, 1e-12, 1e-12}, Run{Mode::tree, 0.0, 1e-12, 1e-12},
                         Run{Mode::tree, 0.5, 3e-3, 3e-5}}) {
    rubble::gravity::Tree tree(settings(run.mode, run.theta));
    tree.build(b.n(), b.x.data(), b.m.data());
    std::vector<double> acc(3 * nq), phi(nq);
    tree.evaluate_points(nq, xq.data(), skip.data(), acc.data(), phi.data());
    // near: RMS of the error over the RMS field (as fix gravity/tree's check reports it); far:
    // the largest relative error
    double d2 = 0.0, a2 = 0.0, far = 0.0;
    for (int q = 0; q < nq; ++q) {
      const double d[3] = {acc[3 * q] - ref[3 * q], acc[3 * q + 1] - ref[3 * q + 1],
                           acc[3 * q + 2] - ref[3 * q + 2]};
      if (q < nnear) {
        d2 += norm3(d) * norm3(d);
        a2 += norm3(&ref[3 * q]) * norm3(&ref[3 * q]);
      } else {
        far = std::max(far, norm3(d) / norm3(&ref[3 * q]));
      }
    }
    const double near = std::sqrt(d2 / a2);
    if (run.theta > 0.0 && run.mode == Mode::tree) {
      // for scale: an evaluation's group walk on the particles themselves, same measure
      std::vector<double> ea(3 * (size_t) b.n()), ep(b.n());
      tree.evaluate(nullptr, ea.data(), ep.data());
      std::printf("  (an evaluation of the particles at theta %.1f: RMS over RMS field %.2e)\n",
                  run.theta, rms_diff(ea, exact(b.x, b.m).a));
    }
    std::printf("  %-6s theta %.1f: error near its particle (RMS over RMS field) %.2e, 5 km out "
                "(largest relative) %.2e\n",
                mode_name(run.mode), run.theta, near, far);
    CHECK_MSG(near < run.tol_near && far < run.tol_far, "%s theta %.2g: %.3g %.3g",
              mode_name(run.mode), run.theta, near, far);
  }
}

// A field taken back from a restart record (restore) serves a reuse step with movers exactly as
// the refresh's own did: the tree is rebuilt from the stored positions and masses. Without
// masses (a version-1 record) only the fixed-interval reuse can use it.
void restore()
{
  const Body b = random_ball(1200, 500.0, 20.0, 101);
  double Rt[9];
  rotation(AXIS, 1.3, Rt);
  std::vector<double> disp = offsets(b, 1e-5, 102);
  disp[3 * 7 + 1] += 45.0;
  for (Mode mode : {Mode::tree, Mode::fmm}) {
    Kept k(b, settings(mode), reuse_settings(1e-4, 0.01));
    Refresh r2(settings(mode), reuse_settings(1e-4, 0.01));
    r2.restore(k.r.nkept(), k.r.kept_acc().data(), k.r.kept_phi().data(), k.r.kept_x().data(),
               k.r.kept_m().data());
    Local l1 = moved(b, Rt, SHIFT, disp, 103), l2 = l1;
    const Reuse u1 = reuse(k.r, l1), u2 = reuse(r2, l2);
    const bool same = l1.acc == l2.acc && l1.phi == l2.phi && u1.movers == u2.movers &&
                      u1.estimate == u2.estimate && u1.denergy == u2.denergy;
    Refresh r3(settings(mode), reuse_settings(1e-4, 0.01));
    r3.restore(k.r.nkept(), k.r.kept_acc().data(), k.r.kept_phi().data(), k.r.kept_x().data(),
               nullptr);
    Local l3 = l1;
    SerialReduce serial;
    double de = 0.0;
    const bool f3 = r3.frozen(l3.n(), l3.idx.data(), l3.x.data(), l3.m.data(), l3.acc.data(),
                              l3.phi.data(), de, serial);
    const bool u3 = reuse(r3, l3).ok;
    std::printf("  %-4s movers %d: restored field gives the same step bit for bit %d; without "
                "masses: frozen %d, reuse %d\n",
                mode_name(mode), u1.movers, same, f3, u3);
    CHECK_MSG(u1.ok && u1.movers == 1 && same, "ok %d movers %d same %d", u1.ok, u1.movers, same);
    CHECK_MSG(f3 && !u3, "%d %d", f3, u3);
  }
}

const RubbleTest::Case cases[] = {
    {"best_rotation", best_rotation},
    {"rigid_motion", rigid_motion},
    {"movers_exact", movers_exact},
    {"movers_cut", movers_cut},
    {"stretch_within_tol", stretch_within_tol},
    {"momentum_balance", momentum_balance},
    {"decisions", decisions},
    {"frozen_energy", frozen_energy},
    {"points_walk", points_walk},
    {"restore", restore},
};

}    // namespace

int main(int argc, char **argv)
{
  return RubbleTest::run_cases(cases, argc, argv);
}
