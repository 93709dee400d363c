/* ----------------------------------------------------------------------
   USER-RUBBLE gravity library: the refresh of the field and its reuse in between (keywords
   every and tol of fix gravity/tree). See rubble_gravity_refresh.h for the API and
   docs/fix_gravity_tree.md, "Error-controlled refresh", for the scheme and what it was
   measured to cost and to err; the field is docs/model.md eq. (12).
------------------------------------------------------------------------- */

#include "rubble_gravity_refresh.h"

#include "rubble_gravity_kernels.h"
#include "rubble_jacobi.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

using namespace rubble::gravity;

/* ----------------------------------------------------------------------
   The unit quaternion of the best rotation is the eigenvector of the largest eigenvalue of
   Horn's symmetric 4x4 matrix built from H (Horn 1987), found by Jacobi rotations; the
   rotation matrix follows from the quaternion, so it is orthogonal with determinant +1 by
   construction.
------------------------------------------------------------------------- */

void rubble::gravity::best_rotation(const double *H, double *R)
{
  const double Sxx = H[0], Sxy = H[1], Sxz = H[2], Syx = H[3], Syy = H[4], Syz = H[5], Szx = H[6],
               Szy = H[7], Szz = H[8];
  double N[4][4] = {{Sxx + Syy + Szz, Syz - Szy, Szx - Sxz, Sxy - Syx},
                    {Syz - Szy, Sxx - Syy - Szz, Sxy + Syx, Szx + Sxz},
                    {Szx - Sxz, Sxy + Syx, -Sxx + Syy - Szz, Syz + Szy},
                    {Sxy - Syx, Szx + Sxz, Syz + Szy, -Sxx - Syy + Szz}};
  double V[4][4], ev[4];
  RubbleMath::jacobi_eigen<4>(N, ev, V);
  int best = 0;
  for (int a = 1; a < 4; ++a)
    if (ev[a] > ev[best]) best = a;
  double q0 = V[0][best], qx = V[1][best], qy = V[2][best], qz = V[3][best];
  const double qn = std::sqrt(q0 * q0 + qx * qx + qy * qy + qz * qz);
  if (!(qn > 0.0)) {
    for (int k = 0; k < 9; ++k) R[k] = (k % 4 == 0) ? 1.0 : 0.0;
    return;
  }
  q0 /= qn;
  qx /= qn;
  qy /= qn;
  qz /= qn;
  R[0] = q0 * q0 + qx * qx - qy * qy - qz * qz;
  R[1] = 2.0 * (qx * qy - q0 * qz);
  R[2] = 2.0 * (qx * qz + q0 * qy);
  R[3] = 2.0 * (qx * qy + q0 * qz);
  R[4] = q0 * q0 - qx * qx + qy * qy - qz * qz;
  R[5] = 2.0 * (qy * qz - q0 * qx);
  R[6] = 2.0 * (qx * qz - q0 * qy);
  R[7] = 2.0 * (qy * qz + q0 * qx);
  R[8] = q0 * q0 - qx * qx - qy * qy + qz * qz;
}

/* ---------------------------------------------------------------------- */

Refresh::Refresh(const Settings &s, const RefreshSettings &r) : tree_(s), rset(r) {}

/* ----------------------------------------------------------------------
   momentum yes: the tree's forces are not pairwise symmetric, so take the net force and torque
   out of a field of all n particles (each process sums its own targets; the sums are the same
   on every number of processes up to round-off). Mode direct is left alone: its pairs cancel.
------------------------------------------------------------------------- */

void Refresh::balance(int n, const double *x, const double *m, double *acc, const char *target,
                      Reduce &comm) const
{
  if (!balanced()) return;
  const MassBalance bal = mass_balance(n, x, m);
  double f6[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  balance_sums(bal, n, x, m, acc, target, f6);
  comm.sum(f6, 6);
  balance_correct(bal, f6, n, x, acc, target);
}

/* ---------------------------------------------------------------------- */

Interactions Refresh::refresh(int n, const double *x, const double *m, const char *target,
                              double *acc, double *phi, bool keep, Reduce &comm)
{
  tree_.build(n, x, m);
  const Interactions nint = tree_.evaluate(target, acc, phi);
  balance(n, x, m, acc, target, comm);
  keep_ = false;
  tree_kept = false;
  if (keep) {
    keep_field(n, x, m, target, acc, phi, comm);
    tree_kept = keep_;
  }
  return nint;
}

Interactions Refresh::evaluate(int n, const double *x, const double *m, const char *target,
                               double *acc, double *phi, Reduce &comm) const
{
  Tree fresh(settings());
  fresh.build(n, x, m);
  const Interactions nint = fresh.evaluate(target, acc, phi);
  balance(n, x, m, acc, target, comm);
  return nint;
}

void Refresh::check(int n, const double *x, const double *m, const char *target, const double *acc,
                    double &rms, double &max, Reduce &comm) const
{
  std::vector<double> fa(3 * (size_t) n), fp(n);
  evaluate(n, x, m, target, fa.data(), fp.data(), comm);
  double sums[2] = {0.0, 0.0}, d2max = 0.0;    // sum |a - a_fresh|^2, sum |a_fresh|^2
  for (int s = 0; s < n; ++s) {
    if (target && !target[s]) continue;
    double d2 = 0.0, a2 = 0.0;
    for (int d = 0; d < 3; ++d) {
      const size_t i = 3 * (size_t) s + d;
      d2 += (acc[i] - fa[i]) * (acc[i] - fa[i]);
      a2 += fa[i] * fa[i];
    }
    sums[0] += d2;
    sums[1] += a2;
    d2max = std::max(d2max, d2);
  }
  comm.sum(sums, 2);
  comm.max(&d2max, 1);
  const double arms = sums[1] > 0.0 ? std::sqrt(sums[1] / n) : 1.0;
  rms = sums[1] > 0.0 ? std::sqrt(sums[0] / sums[1]) : 0.0;
  max = std::sqrt(d2max) / arms;
}

/* ----------------------------------------------------------------------
   keep the field of every particle for the steps until the next refresh: particles may change
   processes in between, so every process keeps all of it (stored index, field: 5 numbers per
   target from each process)
------------------------------------------------------------------------- */

void Refresh::keep_field(int n, const double *x, const double *m, const char *target,
                         const double *acc, const double *phi, Reduce &comm)
{
  std::vector<double> mine, all;
  for (int s = 0; s < n; ++s) {
    if (target && !target[s]) continue;
    const double rec[5] = {(double) s, acc[3 * (size_t) s], acc[3 * (size_t) s + 1],
                           acc[3 * (size_t) s + 2], phi[s]};
    mine.insert(mine.end(), rec, rec + 5);
  }
  comm.gather(mine, all);
  facc.assign(3 * (size_t) n, 0.0);
  fphi.assign(n, 0.0);
  for (size_t r = 0; r + 5 <= all.size(); r += 5) {
    const size_t s = (size_t) all[r];
    for (int d = 0; d < 3; ++d) facc[3 * s + d] = all[r + 1 + d];
    fphi[s] = all[r + 4];
  }
  fx0.assign(x, x + 3 * (size_t) n);
  fm.assign(m, m + n);
  set_reference();
  fit_ = RigidFit();
  fit_out.assign(n, 0);
  fit_ref_valid = false;
  // the targets of all processes must be every particle once (the same test on every process)
  keep_ = all.size() == 5 * (size_t) n;
}

void Refresh::restore(int n, const double *acc, const double *phi, const double *x, const double *m)
{
  facc.assign(acc, acc + 3 * (size_t) n);
  fphi.assign(phi, phi + n);
  fx0.assign(x, x + 3 * (size_t) n);
  if (m) {
    fm.assign(m, m + n);
    set_reference();
  } else {
    fm.clear();
  }
  fit_ = RigidFit();
  fit_out.assign(n, 0);
  fit_ref_valid = false;
  tree_kept = false;
  keep_ = true;
}

/* ----------------------------------------------------------------------
   reference centre of mass and size of the error estimate, from the stored positions and
   masses: L is the radius of the uniform sphere with the group's mass-weighted mean square
   radius, sqrt(5/3) r_rms
------------------------------------------------------------------------- */

void Refresh::set_reference()
{
  double mt = 0.0, c[3] = {0.0, 0.0, 0.0}, r2 = 0.0;
  const size_t nf = fm.size();
  for (size_t s = 0; s < nf; ++s) {
    mt += fm[s];
    for (int d = 0; d < 3; ++d) c[d] += fm[s] * fx0[3 * s + d];
  }
  for (int d = 0; d < 3; ++d) ref_com[d] = mt > 0.0 ? c[d] / mt : 0.0;
  for (size_t s = 0; s < nf; ++s)
    for (int d = 0; d < 3; ++d)
      r2 += fm[s] * (fx0[3 * s + d] - ref_com[d]) * (fx0[3 * s + d] - ref_com[d]);
  ref_size = mt > 0.0 ? std::sqrt(5.0 / 3.0 * r2 / mt) : 0.0;
  ref_mass = mt;
}

/* ----------------------------------------------------------------------
   mass and centre at the refresh of the particles in the rigid fit (not fit_out), from the
   stored arrays in stored order: the same numbers on every process and number of processes
------------------------------------------------------------------------- */

void Refresh::fit_reference()
{
  double mt = 0.0, c[3] = {0.0, 0.0, 0.0};
  const size_t nf = fm.size();
  for (size_t s = 0; s < nf; ++s) {
    if (fit_out[s]) continue;
    mt += fm[s];
    for (int d = 0; d < 3; ++d) c[d] += fm[s] * fx0[3 * s + d];
  }
  fit_mass = mt;
  for (int d = 0; d < 3; ++d) fit_com[d] = mt > 0.0 ? c[d] / mt : 0.0;
  fit_ref_valid = true;
}

/* ---------------------------------------------------------------------- */

bool Refresh::frozen(int n, const int *idx, const double *x, const double *m, double *acc,
                     double *phi, double &denergy, Reduce &comm) const
{
  if (!keep_) return false;
  double corr = 0.0;
  int missing = 0;
  for (int k = 0; k < n; ++k) {
    if (idx[k] < 0) {
      ++missing;
      continue;
    }
    const size_t s = idx[k];
    for (int d = 0; d < 3; ++d) acc[3 * k + d] = facc[3 * s + d];
    phi[k] = fphi[s];
    // U(x) ~ U(x0) - sum m a(x0) . (x - x0): energy consistent with the frozen field
    for (int d = 0; d < 3; ++d) corr -= m[k] * facc[3 * s + d] * (x[3 * k + d] - fx0[3 * s + d]);
  }
  int cnt[2] = {missing, n};
  comm.sum(cnt, 2);
  if (cnt[0] > 0 || cnt[1] != nkept()) return false;
  denergy = corr;
  return true;
}

/* ----------------------------------------------------------------------
   The error-controlled reuse (docs/fix_gravity_tree.md, "Error-controlled refresh").
   The field depends only on relative positions, so the stored field is carried along with the
   best-fitting rigid motion of the particles since the refresh (centre of mass X, rotation R:
   a_i = R a_i,ref). The offset of particle i from that motion, delta_i, changes its own field
   by about |grad a| delta_i, i.e. by delta_i/max(d_i, L) relative to the field (d_i its
   distance from X, L the size of the body): inside a body the tidal tensor is ~ G M / L^3,
   outside ~ 2 G M / d^3 against a field G M / d^2. Particles with
   e_i = delta_i/max(d_i, L) > tol are "movers": their field is summed afresh at their current
   positions by a walk of the stored tree, and every field is corrected for the movers'
   displacement as sources (their old term taken out, their new one added, both exact pair
   terms). So a few fast particles, such as debris leaving the body, do not force a refresh;
   the field is recomputed when the movers exceed the fraction `movers` of the particles (their
   correction then costs like a refresh), when every_max steps have passed, or when the
   particles changed.
------------------------------------------------------------------------- */

Reuse Refresh::reuse(int n, const int *idx, const double *x, const double *m, long long steps,
                     double *acc, double *phi, Reduce &comm)
{
  Reuse out;
  if (!keep_ || steps >= rset.every_max) return out;
  int missing = 0;
  for (int k = 0; k < n; ++k) missing += idx[k] < 0;
  int cnt0[2] = {missing, n};
  comm.sum(cnt0, 2);
  const int ntotal = nkept();
  if (cnt0[0] > 0 || cnt0[1] != ntotal || (int) fit_out.size() != ntotal ||
      (int) fm.size() != ntotal)
    return out;

  // The rigid motion is fitted to the particles that are not movers: a particle flagged once
  // stays out of the fit until the next refresh (fit_out), and a pass that flags new movers is
  // repeated without them, so that debris does not drag the fit of the body. Each pass reduces
  // the centre of mass of the fitted particles now (X) and the cross-covariance
  // H = sum m (x0 - X0) x^T (sum m (x0 - X0) = 0, so H needs no current centre); their centre
  // X0 and mass at the refresh come from the stored arrays (fit_reference).
  const double L = ref_size > 0.0 ? ref_size : 1.0;
  const double L2 = L * L, tol2 = rset.tol * rset.tol;
  ybuf.resize(3 * (size_t) n);
  mover_buf.assign(n, 0);
  double *const y = ybuf.data();
  char *const is_mover = mover_buf.data();
  double *const rot = fit_.R;
  const bool bal = balanced();
  double X[3], X0[3];
  // Sums for the step without movers (the common one, filled by the last pass): mass moments of
  // the positions y about the refresh's centre (10, as mass_sums), the force and the torque
  // about that centre of the stored field (6), and the energy change to first order
  double quiet[16];
  double corr_quiet = 0.0, emax = 0.0;
  int nmov = 0;
  // The loops read the stored arrays, the rotation and the centre through local copies: the
  // stores into y and is_mover (a char may alias anything) would otherwise make the compiler
  // reload members on every particle.
  const double *const fx = fx0.data(), *const fa = facc.data();
  const double rc[3] = {ref_com[0], ref_com[1], ref_com[2]};
  for (int pass = 0; pass < 4; ++pass) {
    if (!fit_ref_valid) fit_reference();
    if (!(fit_mass > 0.0)) return out;
    for (int d = 0; d < 3; ++d) X0[d] = fit_com[d];
    // (the sums are kept in a local array that nothing else can see, so that the compiler may
    // hold them in registers; `tot` is handed to the reduction only after the loop)
    double sum[12] = {0.0}, tot[12];
    const char *const out_of_fit = fit_out.data();
    for (int k = 0; k < n; ++k) {
      if (out_of_fit[idx[k]]) continue;
      const double mk = m[k];
      const double *x0 = &fx[3 * (size_t) idx[k]];
      const double *xk = &x[3 * (size_t) k];
      for (int d = 0; d < 3; ++d) sum[d] += mk * xk[d];
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) sum[3 + 3 * a + b] += mk * (x0[a] - X0[a]) * xk[b];
    }
    std::copy(sum, sum + 12, tot);
    comm.sum(tot, 12);
    for (int d = 0; d < 3; ++d) X[d] = tot[d] / fit_mass;
    best_rotation(tot + 3, rot);
    double Rm[9];
    std::copy(rot, rot + 9, Rm);

    // current positions in the reference frame, y = X0 + R^T (x - X), and the estimates
    // e_k = delta_k / max(d_k, L), as squares (the mover test needs no square root)
    int fresh_out = 0, nloc = 0;
    double qsum[16] = {0.0}, corr = 0.0, e2num = 0.0, e2den = 1.0;
    for (int k = 0; k < n; ++k) {
      const int si = idx[k];
      const double *xk = &x[3 * (size_t) k];
      const double q[3] = {xk[0] - X[0], xk[1] - X[1], xk[2] - X[2]};
      const double *x0 = &fx[3 * (size_t) si];
      const double *a0 = &fa[3 * (size_t) si];
      double yk[3], dd = 0.0, qq = 0.0;
      for (int c = 0; c < 3; ++c) {
        yk[c] = X0[c] + Rm[c] * q[0] + Rm[3 + c] * q[1] + Rm[6 + c] * q[2];
        dd += (yk[c] - x0[c]) * (yk[c] - x0[c]);
        qq += q[c] * q[c];
      }
      std::copy(yk, yk + 3, &y[3 * (size_t) k]);
      // e^2 = dd / den, compared by cross-multiplication (no division on the common path)
      const double den = std::max(qq, L2);
      const bool mover = dd > tol2 * den;
      is_mover[k] = mover;
      nloc += mover;
      if (mover && !out_of_fit[si]) ++fresh_out;
      if (!mover && dd * e2den > e2num * den) {
        e2num = dd;
        e2den = den;
      }
      const double mk = m[k];
      for (int c = 0; c < 3; ++c) corr -= mk * a0[c] * (yk[c] - x0[c]);
      if (bal) {
        const double p[3] = {yk[0] - rc[0], yk[1] - rc[1], yk[2] - rc[2]};
        const double f[3] = {mk * a0[0], mk * a0[1], mk * a0[2]};
        qsum[0] += mk;
        qsum[1] += mk * p[0];
        qsum[2] += mk * p[1];
        qsum[3] += mk * p[2];
        qsum[4] += mk * p[0] * p[0];
        qsum[5] += mk * p[1] * p[1];
        qsum[6] += mk * p[2] * p[2];
        qsum[7] += mk * p[0] * p[1];
        qsum[8] += mk * p[0] * p[2];
        qsum[9] += mk * p[1] * p[2];
        qsum[10] += f[0];
        qsum[11] += f[1];
        qsum[12] += f[2];
        qsum[13] += p[1] * f[2] - p[2] * f[1];
        qsum[14] += p[2] * f[0] - p[0] * f[2];
        qsum[15] += p[0] * f[1] - p[1] * f[0];
      }
    }
    std::copy(qsum, qsum + 16, quiet);
    corr_quiet = corr;
    emax = std::sqrt(e2num / e2den);
    int cnt[2] = {fresh_out, nloc};
    comm.sum(cnt, 2);
    nmov = cnt[1];
    if (cnt[0] == 0) break;
    // leave the new movers out of the fit (on every process: the flags are by stored index)
    std::vector<int> mine_new, all_new;
    for (int k = 0; k < n; ++k)
      if (is_mover[k] && !fit_out[idx[k]]) mine_new.push_back(idx[k]);
    comm.gather(mine_new, all_new);
    for (const int si : all_new) fit_out[si] = 1;
    fit_ref_valid = false;
    if (pass == 3) return out;    // the fit does not settle: refresh
  }
  for (int d = 0; d < 3; ++d) {
    fit_.X[d] = X[d];
    fit_.X0[d] = X0[d];
  }
  if (nmov > rset.movers * ntotal) return out;
  if (nmov == 0) return reuse_quiet(n, idx, quiet, corr_quiet, emax, acc, phi, comm);
  return reuse_movers(n, idx, m, nmov, emax, acc, phi, comm);
}

/* ----------------------------------------------------------------------
   no movers (a body at rest in its frame, the common step): the stored field at the refresh's
   positions, balanced about the current positions, turned by R. The same sums as mass_sums()
   and balance_sums() in reuse_movers(), taken in the last pass of the fit and reduced at once;
   the torque about the centre of mass c from the one about ref_com: T = T' - c x F.
------------------------------------------------------------------------- */

Reuse Refresh::reuse_quiet(int n, const int *idx, const double *quiet, double corr, double emax,
                           double *acc, double *phi, Reduce &comm) const
{
  const double *y = ybuf.data(), *fa = facc.data(), *fp = fphi.data();
  // local copies, which the stores into acc cannot alias
  double R[9];
  std::copy(fit_.R, fit_.R + 9, R);
  const double rc[3] = {ref_com[0], ref_com[1], ref_com[2]};
  double eall = emax;
  comm.max(&eall, 1);
  double u[3] = {0.0, 0.0, 0.0}, w[3] = {0.0, 0.0, 0.0}, c[3] = {0.0, 0.0, 0.0};
  if (balanced()) {
    double tot[16];
    std::copy(quiet, quiet + 16, tot);
    comm.sum(tot, 16);
    const MassBalance bal = mass_balance_from_sums(tot);
    if (bal.mass > 0.0) {
      for (int d = 0; d < 3; ++d) c[d] = bal.com[d];
      const double *F = tot + 10;
      const double T[3] = {tot[13] - (c[1] * F[2] - c[2] * F[1]),
                           tot[14] - (c[2] * F[0] - c[0] * F[2]),
                           tot[15] - (c[0] * F[1] - c[1] * F[0])};
      const double *J = bal.inv_inertia;
      for (int d = 0; d < 3; ++d) {
        u[d] = F[d] / bal.mass;
        w[d] = J[3 * d] * T[0] + J[3 * d + 1] * T[1] + J[3 * d + 2] * T[2];
      }
    }
  }
  for (int k = 0; k < n; ++k) {
    const int s = idx[k];
    const double *yk = &y[3 * (size_t) k];
    const double r[3] = {yk[0] - rc[0] - c[0], yk[1] - rc[1] - c[1], yk[2] - rc[2] - c[2]};
    const double a[3] = {fa[3 * (size_t) s] - (u[0] + (w[1] * r[2] - w[2] * r[1])),
                         fa[3 * (size_t) s + 1] - (u[1] + (w[2] * r[0] - w[0] * r[2])),
                         fa[3 * (size_t) s + 2] - (u[2] + (w[0] * r[1] - w[1] * r[0]))};
    for (int d = 0; d < 3; ++d)
      acc[3 * k + d] = R[3 * d] * a[0] + R[3 * d + 1] * a[1] + R[3 * d + 2] * a[2];
    phi[k] = fp[s];
  }
  Reuse out;
  out.ok = true;
  out.estimate = eall;
  out.denergy = corr;
  return out;
}

/* ----------------------------------------------------------------------
   with movers: their field from a walk of the stored tree at their positions mapped back
   (mode direct: the exact sum), every field corrected for the movers as sources (exact pair
   terms, the library's particle-particle kernel of eq. (12)), then balanced and turned by R
------------------------------------------------------------------------- */

Reuse Refresh::reuse_movers(int n, const int *idx, const double *m, int nmov, double emax,
                            double *acc, double *phi, Reduce &comm)
{
  const double *y = ybuf.data();
  const char *is_mover = mover_buf.data();
  const double *R = fit_.R;
  const int ntotal = nkept();
  std::vector<double> mov;    // per local mover: stored index, mass, y (3)
  std::vector<int> qs;        // stored indices of my movers, and their positions y
  std::vector<double> qy;
  for (int k = 0; k < n; ++k) {
    const double *yk = &y[3 * (size_t) k];
    if (is_mover[k]) {
      qs.push_back(idx[k]);
      qy.insert(qy.end(), yk, yk + 3);
      mov.push_back(idx[k]);
      mov.push_back(m[k]);
      mov.insert(mov.end(), yk, yk + 3);
    }
  }
  double eall = emax;
  comm.max(&eall, 1);

  // every mover on every process, in stored order (the same sums on any number of processes)
  std::vector<double> all;
  comm.gather(mov, all);
  std::vector<int> order(nmov);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&all](int a, int b) { return all[5 * a] < all[5 * b]; });

  // movers of this process: a walk of the stored tree at their current (reference-frame)
  // position
  if (!tree_kept) {
    // after a restart: the tree of the stored field, from the stored positions and masses
    tree_.build(ntotal, fx0.data(), fm.data());
    tree_kept = true;
  }
  const int nq = static_cast<int>(qs.size());
  std::vector<double> qa(3 * (size_t) nq), qp(nq);
  if (nq > 0) tree_.evaluate_points(nq, qy.data(), qs.data(), qa.data(), qp.data());

  // Where a correction may be left out (RefreshSettings::cut). Mover j's correction of the
  // field at particle i is K(y_j - y_i) - K(x0_j - t_i), with K(r) = m_j r / |r|^3 (G = 1) and
  // t_i where i's reused field was taken (x0_i, or y_i for a mover). The two arguments differ by
  // Delta = (y_j - x0_j) - (y_i - t_i), |Delta| <= D_j = |y_j - x0_j| + (the largest offset of
  // a non-mover), and the Jacobian of K has norm 2 m_j / |r|^3, so along the segment between
  // them the correction is at most 2 m_j D_j / (|x0_j - t_i| - D_j)^3 (Plummer softening only
  // lowers it). It is below the share b = cut tol M / L^2 / nmov wherever
  // |x0_j - t_i| >= R_j = D_j + (2 m_j D_j / b)^(1/3): there it is left out. Every process
  // takes the same decisions (stored positions, gathered movers, a reduced maximum).
  std::vector<double> cut_x, cut_r, cut_r2;    // per mover in stored order: x0_j (3), R_j, R_j^2
  {
    double dnm = 0.0;
    for (int k = 0; k < n; ++k) {
      if (is_mover[k]) continue;
      const double *yk = &y[3 * (size_t) k], *x0 = &fx0[3 * (size_t) idx[k]];
      const double dx = yk[0] - x0[0], dy = yk[1] - x0[1], dz = yk[2] - x0[2];
      dnm = std::max(dnm, dx * dx + dy * dy + dz * dz);
    }
    dnm = std::sqrt(dnm);
    comm.max(&dnm, 1);
    const double L = ref_size > 0.0 ? ref_size : 1.0;
    const double share = rset.cut * rset.tol * ref_mass / (L * L) / std::max(nmov, 1);
    cut_x.reserve(3 * (size_t) nmov);
    cut_r.reserve(nmov);
    cut_r2.reserve(nmov);
    for (const int o : order) {
      const double *r = &all[5 * (size_t) o];
      const double *xj = &fx0[3 * (size_t) r[0]];
      const double dx = r[2] - xj[0], dy = r[3] - xj[1], dz = r[4] - xj[2];
      const double D = std::sqrt(dx * dx + dy * dy + dz * dz) + dnm;
      const double R = share > 0.0 ? D + std::cbrt(2.0 * r[1] * D / share)
                                   : std::numeric_limits<double>::infinity();
      cut_x.insert(cut_x.end(), xj, xj + 3);
      cut_r.push_back(R);
      cut_r2.push_back(R * R);
    }
  }

  // the field of every local particle in the reference frame, corrected for the movers as
  // sources, then turned by R; the energy to first order in the residual offsets
  const double G = settings().G, e2 = settings().softening * settings().softening;
  double corr = 0.0;
  int iq = 0;
  // The particles go in blocks of consecutive local ones (near each other: LAMMPS sorts atoms
  // in space): a mover is tried on a block only if its sphere R_j reaches the block's bounding
  // sphere (centre c, radius h: |x0_j - t| < R_j for a t of the block needs |x0_j - c| < R_j + h).
  // The same pairs as trying every particle alone, in the same order.
  constexpr int BLOCK = 32;
  std::vector<int> near;
  near.reserve(nmov);
  for (int k0 = 0; k0 < n; k0 += BLOCK) {
    const int k1 = std::min(n, k0 + BLOCK);
    double lo[3], hi[3];
    for (int d = 0; d < 3; ++d) {
      lo[d] = std::numeric_limits<double>::infinity();
      hi[d] = -lo[d];
    }
    for (int k = k0; k < k1; ++k) {
      const double *t = is_mover[k] ? &y[3 * (size_t) k] : &fx0[3 * (size_t) idx[k]];
      for (int d = 0; d < 3; ++d) {
        lo[d] = std::min(lo[d], t[d]);
        hi[d] = std::max(hi[d], t[d]);
      }
    }
    const double c[3] = {0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])};
    const double h =
        0.5 * std::sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                        (hi[2] - lo[2]) * (hi[2] - lo[2]));
    near.clear();
    for (int io = 0; io < nmov; ++io) {
      const double *xj = &cut_x[3 * (size_t) io];
      const double dx = xj[0] - c[0], dy = xj[1] - c[1], dz = xj[2] - c[2];
      const double reach = (cut_r[io] + h) * (1.0 + 1e-12);
      if (dx * dx + dy * dy + dz * dz < reach * reach) near.push_back(io);
    }
    for (int k = k0; k < k1; ++k) {
      const int s = idx[k];
      const double mk = m[k];
      const double *yk = &y[3 * (size_t) k];
      const double *x0 = &fx0[3 * (size_t) s];
      double a[3], ph;
      const double *told;    // where the stored (or walked) field holds the movers' old terms
      if (is_mover[k]) {
        for (int d = 0; d < 3; ++d) a[d] = qa[3 * (size_t) iq + d];
        ph = qp[iq];
        ++iq;
        told = yk;
      } else {
        for (int d = 0; d < 3; ++d) a[d] = facc[3 * (size_t) s + d];
        ph = fphi[s];
        told = x0;
      }
      // with G = 1, per mover j: + its term from y_j, - its term from x0_j at `told` (each a
      // single source of the particle-particle kernel)
      kernels::Field da{0.0, 0.0, 0.0, 0.0};
      for (const int io : near) {
        const double *xj = &cut_x[3 * (size_t) io];
        const double cx = xj[0] - told[0], cy = xj[1] - told[1], cz = xj[2] - told[2];
        if (cx * cx + cy * cy + cz * cz >= cut_r2[io]) continue;
        const double *r = &all[5 * (size_t) order[io]];
        const int sj = static_cast<int>(r[0]);
        if (sj == s) continue;
        kernels::pp_scalar(r + 2, r + 3, r + 4, r + 1, 0, 1, yk[0], yk[1], yk[2], e2, da);
        kernels::Field old{0.0, 0.0, 0.0, 0.0};
        kernels::pp_scalar(xj, xj + 1, xj + 2, &fm[sj], 0, 1, told[0], told[1], told[2], e2, old);
        da.ax -= old.ax;
        da.ay -= old.ay;
        da.az -= old.az;
        da.ph -= old.ph;
      }
      a[0] += G * da.ax;
      a[1] += G * da.ay;
      a[2] += G * da.az;
      ph += G * da.ph;
      if (!is_mover[k])
        for (int d = 0; d < 3; ++d) corr -= mk * facc[3 * (size_t) s + d] * (yk[d] - x0[d]);
      corr += 0.5 * mk * (ph - fphi[s]);
      for (int d = 0; d < 3; ++d) acc[3 * k + d] = a[d];
      phi[k] = ph;
    }
  }
  if (balanced()) {
    // the same balance as after an evaluation, in the frame of the refresh (positions y about
    // its centre of mass): the movers' walks and corrections are not pairwise symmetric either
    std::vector<double> yc(y, y + 3 * (size_t) n);
    for (int k = 0; k < n; ++k)
      for (int d = 0; d < 3; ++d) yc[3 * (size_t) k + d] -= ref_com[d];
    double ms[10] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
    mass_sums(n, yc.data(), m, ms);
    comm.sum(ms, 10);
    const MassBalance mb = mass_balance_from_sums(ms);
    double f6[6] = {0, 0, 0, 0, 0, 0};
    balance_sums(mb, n, yc.data(), m, acc, nullptr, f6);
    comm.sum(f6, 6);
    balance_correct(mb, f6, n, yc.data(), acc, nullptr);
  }
  // to the current axes
  for (int k = 0; k < n; ++k) {
    const double a[3] = {acc[3 * k], acc[3 * k + 1], acc[3 * k + 2]};
    for (int d = 0; d < 3; ++d)
      acc[3 * k + d] = R[3 * d] * a[0] + R[3 * d + 1] * a[1] + R[3 * d + 2] * a[2];
  }
  Reuse out;
  out.ok = true;
  out.movers = nmov;
  out.estimate = eall;
  out.denergy = corr;
  return out;
}

/* ---------------------------------------------------------------------- */

double Refresh::memory_usage() const
{
  return tree_.memory_usage() +
         sizeof(double) * (facc.capacity() + fphi.capacity() + fx0.capacity() + fm.capacity() +
                           ybuf.capacity()) +
         fit_out.capacity() + mover_buf.capacity();
}
