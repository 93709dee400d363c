/* ----------------------------------------------------------------------
   USER-RUBBLE: fix gravity/tree (Barnes-Hut self-gravity, and cell-cell interactions with local
   Taylor expansions in mode fmm). The fix parses its arguments, all-gathers the group, hands it
   to the gravity library (rubble_gravity_tree.h) and applies the field; see fix_gravity_tree.h
   and docs/fix_gravity_tree.md for the method, its accuracy and its limits.
------------------------------------------------------------------------- */

#include "fix_gravity_tree.h"

#include "rubble_jacobi.h"

#include "atom.h"
#include "comm.h"
#include "domain.h"
#include "error.h"
#include "group.h"
#include "update.h"
#include "utils.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <limits>
#include <numeric>

using namespace LAMMPS_NS;
using namespace FixConst;

namespace {
// Number of entries of the global output vector.
constexpr int NVECTOR = 18;
// Version tag of the restart record (2: with the masses of the stored field, for mode tol).
constexpr double RESTART_VERSION = 2.0;

// Field of one source (mass m at s) at the point t, G = 1: a += m d/|d|^3, phi -= m/|d|.
inline void pair_field(const double *t, const double *s, double m, double e2, double *a, double &ph)
{
  const double dx = s[0] - t[0], dy = s[1] - t[1], dz = s[2] - t[2];
  const double d2 = dx * dx + dy * dy + dz * dz;
  if (!(d2 > 0.0)) return;
  const double rinv = 1.0 / std::sqrt(d2 + e2);
  const double mr = m * rinv, mr3 = mr * rinv * rinv;
  a[0] += mr3 * dx;
  a[1] += mr3 * dy;
  a[2] += mr3 * dz;
  ph -= mr;
}

// Every rank's values, concatenated in rank order, on every rank.
template <class T>
void allgather_all(MPI_Comm comm, MPI_Datatype type, const std::vector<T> &mine,
                   std::vector<T> &all)
{
  int nprocs = 1;
  MPI_Comm_size(comm, &nprocs);
  std::vector<int> cnt(nprocs), dsp(nprocs);
  const int n = static_cast<int>(mine.size());
  MPI_Allgather(&n, 1, MPI_INT, cnt.data(), 1, MPI_INT, comm);
  int tot = 0;
  for (int p = 0; p < nprocs; ++p) {
    dsp[p] = tot;
    tot += cnt[p];
  }
  all.resize(tot);
  MPI_Allgatherv(mine.data(), n, type, all.data(), cnt.data(), dsp.data(), type, comm);
}

// The rotation R (row-major) that best maps the reference offsets p onto the current offsets q,
// minimising sum m |R p - q|^2, from H = sum m p q^T: the unit quaternion is the eigenvector of
// the largest eigenvalue of Horn's symmetric 4x4 matrix (Horn 1987, J. Opt. Soc. Am. A 4:629),
// found by Jacobi rotations.
void best_rotation(const double *H, double *R)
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
}    // namespace

/* ---------------------------------------------------------------------- */

FixGravityTree::FixGravityTree(LAMMPS *lmp, int narg, char **arg) :
    Fix(lmp, narg, arg), refresh_every(1), refresh_tol(0.0), every_max(1000), movers_max(0.005),
    check_every(0), soft(-1.0), momentum(true), ntotal(0), field_valid(false), last_refresh(-1),
    ref_size(0.0), tree_valid(false), fit_ref_valid(false), fit_mass(0.0), err_est(0.0),
    nmovers(0.0), check_rms(0.0), check_max(0.0), energy(0.0), energy_corr_local(0.0),
    energy_corr_step(-1), energy_step(-1), energy_now(0.0), time_last(0.0), time_total(0.0),
    time_force(0.0), nevals(0.0), inter_pp(0.0), inter_pc(0.0), inter_cc(0.0), cpu_last(0.0),
    treedepth_out(0.0), ncells_out(0.0)
{
  com_all[0] = com_all[1] = com_all[2] = 0.0;
  ref_com[0] = ref_com[1] = ref_com[2] = 0.0;
  steps_since = 0;
  for (int k = 0; k < 9; ++k) rot[k] = (k % 4 == 0) ? 1.0 : 0.0;
  bool every_given = false;

  int iarg = 3;
  while (iarg < narg) {
    const std::string key = arg[iarg];
    if (iarg + 1 >= narg)
      error->all(FLERR,
                 "fix gravity/tree: keyword '{}' needs a value (fix ID group gravity/tree "
                 "[theta t] [order 0|2|3] [every k] [tol e] [every_max n] [movers f] [check n] "
                 "[G g] [mode tree|fmm|direct] [soft eps|auto] [simd yes|no] [leaf n] [ngroup n]"
                 " [momentum yes|no])",
                 key);
    const char *val = arg[iarg + 1];
    if (key == "theta") {
      gset.theta = utils::numeric(FLERR, val, false, lmp);
      if (!(gset.theta >= 0.0) || !std::isfinite(gset.theta))
        error->all(FLERR, "fix gravity/tree: theta must be >= 0 (0 = exact), got {}", val);
    } else if (key == "order") {
      const std::string v = val;
      if (v == "0" || v == "monopole")
        gset.order = 0;
      else if (v == "2" || v == "quadrupole")
        gset.order = 2;
      else if (v == "3" || v == "octupole")
        gset.order = 3;
      else
        error->all(FLERR,
                   "fix gravity/tree: order must be 0 (monopole), 2 (quadrupole) or 3 "
                   "(octupole), got '{}' (the dipole about the centre of mass vanishes, so "
                   "order 1 would be order 0)",
                   v);
    } else if (key == "every") {
      every_given = true;
      refresh_every = utils::inumeric(FLERR, val, false, lmp);
      if (refresh_every < 1)
        error->all(FLERR,
                   "fix gravity/tree: every must be >= 1 (recompute the field every k "
                   "steps), got {}",
                   val);
    } else if (key == "tol") {
      refresh_tol = utils::numeric(FLERR, val, false, lmp);
      if (!(refresh_tol >= 0.0) || !(refresh_tol < 1.0))
        error->all(FLERR,
                   "fix gravity/tree: tol must be in [0, 1) (relative field error allowed before "
                   "a refresh; 0 = off), got {}",
                   val);
    } else if (key == "every_max") {
      every_max = utils::inumeric(FLERR, val, false, lmp);
      if (every_max < 1)
        error->all(FLERR, "fix gravity/tree: every_max must be >= 1 (steps), got {}", val);
    } else if (key == "movers") {
      movers_max = utils::numeric(FLERR, val, false, lmp);
      if (!(movers_max >= 0.0) || !(movers_max <= 1.0))
        error->all(FLERR,
                   "fix gravity/tree: movers must be in [0, 1] (fraction of the group "
                   "re-evaluated before a refresh), got {}",
                   val);
    } else if (key == "check") {
      check_every = utils::inumeric(FLERR, val, false, lmp);
      if (check_every < 0)
        error->all(FLERR, "fix gravity/tree: check must be >= 0 (steps; 0 = off), got {}", val);
    } else if (key == "G") {
      gset.G = utils::numeric(FLERR, val, false, lmp);
      if (!(gset.G > 0.0) || !std::isfinite(gset.G))
        error->all(FLERR, "fix gravity/tree: G must be > 0, got {}", val);
    } else if (key == "mode") {
      const std::string v = val;
      if (v == "tree")
        gset.mode = rubble::gravity::Mode::tree;
      else if (v == "fmm")
        gset.mode = rubble::gravity::Mode::fmm;
      else if (v == "direct")
        gset.mode = rubble::gravity::Mode::direct;
      else
        error->all(FLERR, "fix gravity/tree: mode must be 'tree', 'fmm' or 'direct', got '{}'", v);
    } else if (key == "soft") {
      if (strcmp(val, "auto") == 0)
        soft = -1.0;
      else {
        soft = utils::numeric(FLERR, val, false, lmp);
        if (!(soft >= 0.0) || !std::isfinite(soft))
          error->all(FLERR, "fix gravity/tree: soft must be >= 0 or 'auto', got {}", val);
      }
    } else if (key == "momentum") {
      momentum = utils::logical(FLERR, val, false, lmp) != 0;
    } else if (key == "simd") {
      gset.simd = utils::logical(FLERR, val, false, lmp) != 0;
    } else if (key == "leaf") {
      gset.leaf = utils::inumeric(FLERR, val, false, lmp);
      if (gset.leaf < 1 || gset.leaf > 1024)
        error->all(FLERR, "fix gravity/tree: leaf must be in [1, 1024], got {}", val);
    } else if (key == "ngroup") {
      gset.ngroup = utils::inumeric(FLERR, val, false, lmp);
      if (gset.ngroup < 1 || gset.ngroup > 4096)
        error->all(FLERR, "fix gravity/tree: ngroup must be in [1, 4096], got {}", val);
    } else {
      error->all(FLERR,
                 "fix gravity/tree: unknown keyword '{}' (known: theta, order, every, tol, "
                 "every_max, movers, check, G, mode, soft, simd, leaf, ngroup, momentum)",
                 key);
    }
    iarg += 2;
  }
  if (refresh_tol > 0.0 && every_given && refresh_every > 1)
    error->all(FLERR,
               "fix gravity/tree: every {} and tol {} exclude each other (a fixed refresh "
               "interval or an error-controlled one); drop one of them",
               refresh_every, refresh_tol);
  // leaf, ngroup (defaults per mode) and simd (only if this CPU has AVX2 and FMA) are resolved
  // by the library
  tree.set_settings(gset);
  gset = tree.settings();

  // Outputs: the scalar is the group's potential energy (fix_modify energy yes adds it to pe).
  scalar_flag = 1;
  extscalar = 1;
  vector_flag = 1;
  size_vector = NVECTOR;
  extvector = -1;
  extlist = new int[NVECTOR];
  for (int i = 0; i < NVECTOR; ++i) extlist[i] = 0;
  extlist[0] = 1;    // energy is extensive; times and tree statistics are not
  global_freq = 1;
  energy_global_flag = 1;
  virial_global_flag = virial_peratom_flag = 1;
  restart_global = 1;
  dynamic_group_allow = 0;

  check_box();
  if (!atom->tag_enable) error->all(FLERR, "fix gravity/tree needs atom IDs (atom_modify id yes)");
}

/* ---------------------------------------------------------------------- */

FixGravityTree::~FixGravityTree()
{
  delete[] extlist;
  extlist = nullptr;
}

/* ---------------------------------------------------------------------- */

int FixGravityTree::setmask()
{
  return POST_FORCE;
}

/* ---------------------------------------------------------------------- */

void FixGravityTree::check_box() const
{
  if (domain->xperiodic || domain->yperiodic || domain->zperiodic)
    error->all(FLERR,
               "fix gravity/tree: the box is periodic in {}{}{}; self-gravity of an "
               "isolated body needs open boundaries (boundary f, s or m in x, y and z)",
               domain->xperiodic ? "x" : "", domain->yperiodic ? "y" : "",
               domain->zperiodic ? "z" : "");
}

/* ---------------------------------------------------------------------- */

void FixGravityTree::check_mass()
{
  const bigint n = group->count(igroup);
  const double mtot = group->mass(igroup);
  if (n == 0 || !(mtot > 0.0))
    error->all(FLERR,
               "fix gravity/tree: group {} has no mass ({} atoms, total mass {}); "
               "gravity needs massive particles in the group",
               group->names[igroup], n, mtot);
  if (n > std::numeric_limits<int>::max() / 8)
    error->all(FLERR,
               "fix gravity/tree: group {} has {} atoms; the all-gather scheme holds at "
               "most {} (see docs, 'Restrictions')",
               group->names[igroup], n, std::numeric_limits<int>::max() / 8);
}

/* ---------------------------------------------------------------------- */

void FixGravityTree::init()
{
  check_box();
  if (!atom->rmass_flag && !atom->mass)
    error->all(FLERR, "fix gravity/tree needs per-atom masses (rmass, e.g. atom_style sphere) or "
                      "per-type masses (mass command)");
  if (utils::strmatch(update->integrate_style, "^respa"))
    error->all(FLERR, "fix gravity/tree does not support run_style respa");
  check_mass();

  // A tiny softening only guards (nearly) coincident centres: 1e-9 of the smallest radius
  // changes the force between touching spheres by ~1e-19 relative.
  double eps = soft;
  if (eps < 0.0) {
    eps = 0.0;
    if (atom->radius_flag) {
      double rmin = std::numeric_limits<double>::max();
      const int *mask = atom->mask;
      for (int i = 0; i < atom->nlocal; ++i)
        if ((mask[i] & groupbit) && atom->radius[i] > 0.0) rmin = std::min(rmin, atom->radius[i]);
      double rall;
      MPI_Allreduce(&rmin, &rall, 1, MPI_DOUBLE, MPI_MIN, world);
      if (rall < std::numeric_limits<double>::max()) eps = 1.0e-9 * rall;
    }
  }
  gset.softening = eps;
  tree.set_settings(gset);
}

/* ---------------------------------------------------------------------- */

void FixGravityTree::setup(int vflag)
{
  post_force(vflag);
}

/* ---------------------------------------------------------------------- */

void FixGravityTree::find_mine()
{
  mine.clear();
  const int *mask = atom->mask;
  for (int i = 0; i < atom->nlocal; ++i)
    if (mask[i] & groupbit) mine.push_back(i);
  acc.assign(3 * mine.size(), 0.0);
  phi.assign(mine.size(), 0.0);
}

/* ---------------------------------------------------------------------- */

void FixGravityTree::post_force(int vflag)
{
  const double t_enter = MPI_Wtime();
  v_init(vflag);

  bool fresh = true;
  const bigint step = update->ntimestep;
  nmovers = 0.0;
  err_est = 0.0;
  if (refresh_tol > 0.0) {
    // (also on the step of the last evaluation, e.g. the setup of a following run: the stored
    // field is current then, and reusing it gives it back exactly)
    if (field_valid && step >= last_refresh) fresh = !reuse_tolerant();
  } else if (refresh_every > 1 && field_valid) {
    const bigint since = step - last_refresh;
    if (since > 0 && since < refresh_every && step % refresh_every != 0) fresh = !reuse_field();
  }
  if (fresh) evaluate();
  steps_since = step - last_refresh;
  if (check_every > 0 && !fresh && step % check_every == 0) check_field();

  double **x = atom->x;
  double **f = atom->f;
  const double *rmass = atom->rmass;
  const double *tmass = atom->mass;
  const int *type = atom->type;
  const int n = static_cast<int>(mine.size());
  for (int k = 0; k < n; ++k) {
    const int i = mine[k];
    const double m = rmass ? rmass[i] : tmass[type[i]];
    const double fx = m * acc[3 * k], fy = m * acc[3 * k + 1], fz = m * acc[3 * k + 2];
    f[i][0] += fx;
    f[i][1] += fy;
    f[i][2] += fz;
    if (evflag) {
      // Positions about the group's centre of mass make the virial independent of the origin
      // even though tree forces do not sum exactly to zero.
      const double rx = x[i][0] - com_all[0], ry = x[i][1] - com_all[1], rz = x[i][2] - com_all[2];
      double v[6] = {rx * fx, ry * fy, rz * fz, rx * fy, rx * fz, ry * fz};
      v_tally(i, v);
    }
  }
  time_force += MPI_Wtime() - t_enter;
}

/* ----------------------------------------------------------------------
   all-gather x, m, ID of the group; order by ID so that every rank count builds the same tree
------------------------------------------------------------------------- */

void FixGravityTree::gather()
{
  find_mine();
  const int n = static_cast<int>(mine.size());
  const int nprocs = comm->nprocs;
  double **x = atom->x;
  const double *rmass = atom->rmass;
  const double *tmass = atom->mass;
  const int *type = atom->type;
  const tagint *tag = atom->tag;

  std::vector<double> sendbuf(5 * (size_t) n);
  for (int k = 0; k < n; ++k) {
    const int i = mine[k];
    sendbuf[5 * k] = x[i][0];
    sendbuf[5 * k + 1] = x[i][1];
    sendbuf[5 * k + 2] = x[i][2];
    sendbuf[5 * k + 3] = rmass ? rmass[i] : tmass[type[i]];
    sendbuf[5 * k + 4] = (double) tag[i];
  }
  counts.assign(nprocs, 0);
  displs.assign(nprocs, 0);
  MPI_Allgather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, world);
  std::vector<int> c5(nprocs), d5(nprocs);
  ntotal = 0;
  for (int p = 0; p < nprocs; ++p) {
    displs[p] = ntotal;
    ntotal += counts[p];
    c5[p] = 5 * counts[p];
    d5[p] = 5 * displs[p];
  }
  std::vector<double> recv(5 * (size_t) ntotal);
  MPI_Allgatherv(sendbuf.data(), 5 * n, MPI_DOUBLE, recv.data(), c5.data(), d5.data(), MPI_DOUBLE,
                 world);

  // Order by atom ID. IDs are usually dense (1..N), and then a placement by ID is O(N); sparse
  // IDs fall back to a sort. Either way the order is the same on every rank.
  gsrc.resize(ntotal);
  double tmin = std::numeric_limits<double>::max(), tmax = -tmin;
  for (int g = 0; g < ntotal; ++g) {
    tmin = std::min(tmin, recv[5 * (size_t) g + 4]);
    tmax = std::max(tmax, recv[5 * (size_t) g + 4]);
  }
  if (ntotal > 0 && tmax - tmin < 4.0 * ntotal) {
    std::vector<int> slot((size_t) (tmax - tmin) + 1, -1);
    for (int g = 0; g < ntotal; ++g) slot[(size_t) (recv[5 * (size_t) g + 4] - tmin)] = g;
    int s = 0;
    for (const int g : slot)
      if (g >= 0) gsrc[s++] = g;
  } else {
    std::iota(gsrc.begin(), gsrc.end(), 0);
    std::sort(gsrc.begin(), gsrc.end(), [&recv](int a, int b) {
      return recv[5 * (size_t) a + 4] < recv[5 * (size_t) b + 4];
    });
  }
  stag.resize(ntotal);
  gx.resize(3 * (size_t) ntotal);
  gm.resize(ntotal);
  double mtot = 0.0, cm[3] = {0.0, 0.0, 0.0};
  for (int s = 0; s < ntotal; ++s) {
    const double *r = &recv[5 * (size_t) gsrc[s]];
    gx[3 * s] = r[0];
    gx[3 * s + 1] = r[1];
    gx[3 * s + 2] = r[2];
    gm[s] = r[3];
    stag[s] = r[4];
    mtot += r[3];
    cm[0] += r[3] * r[0];
    cm[1] += r[3] * r[1];
    cm[2] += r[3] * r[2];
  }
  for (int d = 0; d < 3; ++d) com_all[d] = mtot > 0.0 ? cm[d] / mtot : 0.0;
}

/* ----------------------------------------------------------------------
   momentum yes: the tree's forces are not pairwise symmetric, so take the net force and torque
   out of a field of the whole group in sorted order (each rank sums its own targets; the sums
   are the same on every rank count up to round-off)
------------------------------------------------------------------------- */

void FixGravityTree::balance(const double *x, const double *m, double *a, const char *tg)
{
  if (!momentum || gset.mode == rubble::gravity::Mode::direct) return;
  const rubble::gravity::MassBalance bal = rubble::gravity::mass_balance(ntotal, x, m);
  double mine6[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0}, all6[6];
  rubble::gravity::balance_sums(bal, ntotal, x, m, a, tg, mine6);
  MPI_Allreduce(mine6, all6, 6, MPI_DOUBLE, MPI_SUM, world);
  rubble::gravity::balance_correct(bal, all6, ntotal, x, a, tg);
}

/* ----------------------------------------------------------------------
   gather, hand the group to the library (rubble_gravity_tree.h), take back the field of my
   atoms, and reduce energy, timings and interaction counts
------------------------------------------------------------------------- */

void FixGravityTree::evaluate()
{
  const double t0 = MPI_Wtime();
  const std::clock_t c0 = std::clock();
  gather();

  // the targets of this rank: its own group atoms, in the library's (sorted) order
  const int lo = displs[comm->me], hi = lo + counts[comm->me];
  target.assign(ntotal, 0);
  for (int s = 0; s < ntotal; ++s) target[s] = gsrc[s] >= lo && gsrc[s] < hi;
  sacc.resize(3 * (size_t) ntotal);
  sphi.resize(ntotal);
  tree.build(ntotal, gx.data(), gm.data());
  const rubble::gravity::Interactions nint = tree.evaluate(target.data(), sacc.data(), sphi.data());
  balance(gx.data(), gm.data(), sacc.data(), target.data());
  for (int s = 0; s < ntotal; ++s) {
    if (!target[s]) continue;
    const int k = gsrc[s] - lo;
    acc[3 * k] = sacc[3 * (size_t) s];
    acc[3 * k + 1] = sacc[3 * (size_t) s + 1];
    acc[3 * k + 2] = sacc[3 * (size_t) s + 2];
    phi[k] = sphi[s];
  }

  const double *rmass = atom->rmass;
  const double *tmass = atom->mass;
  const int *type = atom->type;
  double elocal = 0.0;
  for (size_t k = 0; k < mine.size(); ++k) {
    const int i = mine[k];
    elocal += 0.5 * (rmass ? rmass[i] : tmass[type[i]]) * phi[k];
  }
  const double tlocal = MPI_Wtime() - t0;
  const double clocal = double(std::clock() - c0) / CLOCKS_PER_SEC;

  double in[6] = {elocal, nint.pp, nint.pc, tlocal, nint.cc, clocal}, out[6];
  MPI_Allreduce(in, out, 6, MPI_DOUBLE, MPI_SUM, world);
  energy = out[0];
  const double nn = ntotal > 0 ? (double) ntotal : 1.0;
  inter_pp = out[1] / nn;
  inter_pc = out[2] / nn;
  inter_cc = out[4] / nn;
  cpu_last = out[5] / comm->nprocs;     // mean over ranks
  time_last = out[3] / comm->nprocs;    // mean over ranks
  time_total += time_last;
  nevals += 1.0;
  ncells_out = (double) tree.ncells();
  treedepth_out = (double) tree.depth();
  last_refresh = update->ntimestep;
  energy_step = -1;
  energy_corr_step = -1;

  if (refresh_every > 1 || refresh_tol > 0.0)
    store_field();
  else
    field_valid = false;
  tree_valid = refresh_tol > 0.0;
}

/* ----------------------------------------------------------------------
   keep the field of every group atom (by ID) for the steps until the next refresh; atoms may
   change ranks in between, so every rank keeps all of it
------------------------------------------------------------------------- */

void FixGravityTree::store_field()
{
  const int nprocs = comm->nprocs;
  const int n = static_cast<int>(mine.size());
  std::vector<double> send(4 * (size_t) n);
  for (int k = 0; k < n; ++k) {
    send[4 * k] = acc[3 * k];
    send[4 * k + 1] = acc[3 * k + 1];
    send[4 * k + 2] = acc[3 * k + 2];
    send[4 * k + 3] = phi[k];
  }
  std::vector<int> c4(nprocs), d4(nprocs);
  for (int p = 0; p < nprocs; ++p) {
    c4[p] = 4 * counts[p];
    d4[p] = 4 * displs[p];
  }
  std::vector<double> recv(4 * (size_t) ntotal);
  MPI_Allgatherv(send.data(), 4 * n, MPI_DOUBLE, recv.data(), c4.data(), d4.data(), MPI_DOUBLE,
                 world);
  facc.resize(3 * (size_t) ntotal);
  fphi.resize(ntotal);
  fx0.resize(3 * (size_t) ntotal);
  for (int s = 0; s < ntotal; ++s) {
    const double *r = &recv[4 * (size_t) gsrc[s]];
    facc[3 * s] = r[0];
    facc[3 * s + 1] = r[1];
    facc[3 * s + 2] = r[2];
    fphi[s] = r[3];
  }
  std::copy(gx.begin(), gx.end(), fx0.begin());
  fm.assign(gm.begin(), gm.end());
  set_reference();
  for (int k = 0; k < 9; ++k) rot[k] = (k % 4 == 0) ? 1.0 : 0.0;
  fit_out.assign(ntotal, 0);
  fit_ref_valid = false;
  field_valid = true;
}

/* ----------------------------------------------------------------------
   between refreshes: look up the stored field by atom ID; false (on every rank) if any group
   atom is unknown or the group changed size, and the caller then recomputes
------------------------------------------------------------------------- */

/* ----------------------------------------------------------------------
   the stored index (position in stag) of every atom of `mine` into sidx, -1 where the atom was
   not stored; returns how many are missing. The indices of the last call are checked against
   the tags first, in one sequential pass: atoms change places only when they are sorted or
   migrate, so the binary searches run only then (they cost as much as the rest of a reuse step
   on an 18,000-particle body).
------------------------------------------------------------------------- */

int FixGravityTree::stored_indices()
{
  const tagint *tag = atom->tag;
  const int n = static_cast<int>(mine.size());
  const int ns = static_cast<int>(stag.size());
  bool same = static_cast<int>(sidx.size()) == n;
  for (int k = 0; same && k < n; ++k) {
    const int si = sidx[k];
    same = si >= 0 && si < ns && stag[si] == (double) tag[mine[k]];
  }
  if (same) return 0;
  sidx.assign(n, -1);
  int missing = 0;
  for (int k = 0; k < n; ++k) {
    const double t = (double) tag[mine[k]];
    const auto it = std::lower_bound(stag.begin(), stag.end(), t);
    if (it == stag.end() || *it != t)
      ++missing;
    else
      sidx[k] = static_cast<int>(it - stag.begin());
  }
  return missing;
}

/* ---------------------------------------------------------------------- */

bool FixGravityTree::reuse_field()
{
  find_mine();
  double **x = atom->x;
  const double *rmass = atom->rmass;
  const double *tmass = atom->mass;
  const int *type = atom->type;
  double corr = 0.0;
  const int missing = stored_indices();
  const int n = static_cast<int>(mine.size());
  for (int k = 0; k < n; ++k) {
    const int i = mine[k];
    if (sidx[k] < 0) continue;
    const size_t s = sidx[k];
    for (int d = 0; d < 3; ++d) acc[3 * k + d] = facc[3 * s + d];
    phi[k] = fphi[s];
    const double m = rmass ? rmass[i] : tmass[type[i]];
    // U(x) ~ U(x0) - sum m a(x0) . (x - x0): energy consistent with the frozen field
    for (int d = 0; d < 3; ++d) corr -= m * facc[3 * s + d] * (x[i][d] - fx0[3 * s + d]);
  }
  int in[2] = {missing, n}, out[2];
  MPI_Allreduce(in, out, 2, MPI_INT, MPI_SUM, world);
  if (out[0] > 0 || out[1] != ntotal) return false;
  energy_corr_local = corr;
  energy_corr_step = update->ntimestep;
  return true;
}

/* ---------------------------------------------------------------------- */

/* ----------------------------------------------------------------------
   reference centre of mass and size of the error estimate of mode tol, from the stored
   positions and masses: the radius of the uniform sphere with the group's mass-weighted mean
   square radius
------------------------------------------------------------------------- */

void FixGravityTree::set_reference()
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
}

/* ----------------------------------------------------------------------
   mode tol: mass and centre at the refresh of the particles in the rigid fit (not fit_out),
   from the stored arrays in stored order: the same numbers on every rank and rank count
------------------------------------------------------------------------- */

void FixGravityTree::fit_reference()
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

/* ----------------------------------------------------------------------
   mode tol, between refreshes (docs/fix_gravity_tree.md, "Error-controlled refresh").
   The field depends only on relative positions, so the stored field is carried along with the
   best-fitting rigid motion of the group since the refresh (centre of mass X, rotation R:
   a_i = R a_i,ref). The offset of particle i from that motion, delta_i, changes its own field by
   about |grad a| delta_i, i.e. by delta_i/max(d_i, L) relative to the field (d_i its distance
   from X, L the group's size): inside a body the tidal tensor is ~ G M / L^3, outside
   ~ 2 G M / d^3 against a field G M / d^2. Particles with e_i = delta_i/max(d_i, L) > tol are
   "movers": their field is summed afresh at their current positions by a walk of the stored
   tree, and every field is corrected for the movers' displacement as sources (their old term
   taken out, their new one added, both exact pair terms). So a few fast particles, such as
   debris leaving the body, do not force a refresh; the field is recomputed when the movers
   exceed the fraction `movers` of the group (their correction then costs like a refresh), when
   every_max steps have passed, or when the group changed. Returns false (on every rank) when
   the caller must evaluate afresh.
------------------------------------------------------------------------- */

bool FixGravityTree::reuse_tolerant()
{
  const bigint since = update->ntimestep - last_refresh;
  if (since >= every_max) return false;
  find_mine();
  double **x = atom->x;
  const double *rmass = atom->rmass;
  const double *tmass = atom->mass;
  const int *type = atom->type;
  const int n = static_cast<int>(mine.size());

  // stored index of every local group atom
  const int missing = stored_indices();

  int in2[2] = {missing, n}, out2[2];
  MPI_Allreduce(in2, out2, 2, MPI_INT, MPI_SUM, world);
  if (out2[0] > 0 || out2[1] != ntotal || (int) fit_out.size() != ntotal) return false;

  // The rigid motion is fitted to the particles that are not movers: a particle flagged once
  // stays out of the fit until the next refresh (fit_out), and a pass that flags new movers is
  // repeated without them, so that debris does not drag the fit of the body. Each pass reduces
  // the centre of mass of the fitted particles now (X) and the cross-covariance
  // H = sum m (x0 - X0) x^T (sum m (x0 - X0) = 0, so H needs no current centre); their centre
  // X0 and mass at the refresh come from the stored arrays (fit_reference).
  const double L = ref_size > 0.0 ? ref_size : 1.0;
  const double L2 = L * L, tol2 = refresh_tol * refresh_tol;
  ybuf.resize(3 * (size_t) n);
  mover_buf.assign(n, 0);
  double *const y = ybuf.data();
  char *const is_mover = mover_buf.data();
  const bool balanced = momentum && gset.mode != rubble::gravity::Mode::direct;
  double X[3], X0[3];
  // Sums for the step without movers (the common one, filled by the last pass): mass moments of
  // the positions y about the refresh's centre (10, as mass_sums), the force and the torque
  // about that centre of the stored field (6), and the energy change to first order
  double quiet[16];
  double corr_quiet = 0.0, emax = 0.0;
  int nloc = 0, nmov = 0;
  for (int pass = 0; pass < 4; ++pass) {
    if (!fit_ref_valid) fit_reference();
    if (!(fit_mass > 0.0)) return false;
    for (int d = 0; d < 3; ++d) X0[d] = fit_com[d];
    // (the sums are kept in a local array that nothing else can see, so that the compiler may
    // hold them in registers; `loc` is handed to MPI only after the loop)
    double sum[12] = {0.0}, loc[12], tot[12];
    for (int k = 0; k < n; ++k) {
      if (fit_out[sidx[k]]) continue;
      const int i = mine[k];
      const double m = rmass ? rmass[i] : tmass[type[i]];
      const double *x0 = &fx0[3 * (size_t) sidx[k]];
      for (int d = 0; d < 3; ++d) sum[d] += m * x[i][d];
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) sum[3 + 3 * a + b] += m * (x0[a] - X0[a]) * x[i][b];
    }
    std::copy(sum, sum + 12, loc);
    MPI_Allreduce(loc, tot, 12, MPI_DOUBLE, MPI_SUM, world);
    for (int d = 0; d < 3; ++d) X[d] = tot[d] / fit_mass;
    best_rotation(tot + 3, rot);

    // current positions in the reference frame, y = X0 + R^T (x - X), and the estimates
    // e_k = delta_k / max(d_k, L), as squares (the mover test needs no square root)
    int fresh_out = 0;
    nloc = 0;
    double qsum[16] = {0.0}, corr = 0.0, e2num = 0.0, e2den = 1.0;
    for (int k = 0; k < n; ++k) {
      const int i = mine[k];
      const int si = sidx[k];
      const double q[3] = {x[i][0] - X[0], x[i][1] - X[1], x[i][2] - X[2]};
      const double *x0 = &fx0[3 * (size_t) si];
      const double *a0 = &facc[3 * (size_t) si];
      double *yk = &y[3 * (size_t) k];
      double dd = 0.0, qq = 0.0;
      for (int c = 0; c < 3; ++c) {
        yk[c] = X0[c] + rot[c] * q[0] + rot[3 + c] * q[1] + rot[6 + c] * q[2];
        dd += (yk[c] - x0[c]) * (yk[c] - x0[c]);
        qq += q[c] * q[c];
      }
      // e^2 = dd / den, compared by cross-multiplication (no division on the common path)
      const double den = std::max(qq, L2);
      is_mover[k] = dd > tol2 * den;
      nloc += is_mover[k];
      if (is_mover[k] && !fit_out[si]) ++fresh_out;
      if (!is_mover[k] && dd * e2den > e2num * den) {
        e2num = dd;
        e2den = den;
      }
      const double m = rmass ? rmass[i] : tmass[type[i]];
      for (int c = 0; c < 3; ++c) corr -= m * a0[c] * (yk[c] - x0[c]);
      if (balanced) {
        const double p[3] = {yk[0] - ref_com[0], yk[1] - ref_com[1], yk[2] - ref_com[2]};
        const double f[3] = {m * a0[0], m * a0[1], m * a0[2]};
        qsum[0] += m;
        qsum[1] += m * p[0];
        qsum[2] += m * p[1];
        qsum[3] += m * p[2];
        qsum[4] += m * p[0] * p[0];
        qsum[5] += m * p[1] * p[1];
        qsum[6] += m * p[2] * p[2];
        qsum[7] += m * p[0] * p[1];
        qsum[8] += m * p[0] * p[2];
        qsum[9] += m * p[1] * p[2];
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
    int cnt[2] = {fresh_out, nloc}, cnt_all[2];
    MPI_Allreduce(cnt, cnt_all, 2, MPI_INT, MPI_SUM, world);
    nmov = cnt_all[1];
    if (cnt_all[0] == 0) break;
    // leave the new movers out of the fit (on every rank: the flags are by stored index)
    std::vector<int> mine_new, all_new;
    for (int k = 0; k < n; ++k)
      if (is_mover[k] && !fit_out[sidx[k]]) mine_new.push_back(sidx[k]);
    allgather_all(world, MPI_INT, mine_new, all_new);
    for (const int si : all_new) fit_out[si] = 1;
    fit_ref_valid = false;
    if (pass == 3) return false;    // the fit does not settle: refresh
  }
  if (nmov > movers_max * ntotal) return false;
  const double *R = rot;
  double eall = 0.0;

  if (nmov == 0) {
    // No movers (a body at rest in its frame, the common step): the stored field at the
    // refresh's positions, balanced about the current positions, turned by R. The same sums as
    // mass_sums() and balance_sums() below, taken in the loop above and reduced at once; the
    // torque about the centre of mass c from the one about ref_com: T = T' - c x F.
    MPI_Allreduce(&emax, &eall, 1, MPI_DOUBLE, MPI_MAX, world);
    double u[3] = {0.0, 0.0, 0.0}, w[3] = {0.0, 0.0, 0.0}, c[3] = {0.0, 0.0, 0.0};
    if (balanced) {
      double tot[16];
      MPI_Allreduce(quiet, tot, 16, MPI_DOUBLE, MPI_SUM, world);
      const rubble::gravity::MassBalance bal = rubble::gravity::mass_balance_from_sums(tot);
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
      const int s = sidx[k];
      const double *yk = &y[3 * (size_t) k];
      const double r[3] = {yk[0] - ref_com[0] - c[0], yk[1] - ref_com[1] - c[1],
                           yk[2] - ref_com[2] - c[2]};
      const double a[3] = {facc[3 * (size_t) s] - (u[0] + (w[1] * r[2] - w[2] * r[1])),
                           facc[3 * (size_t) s + 1] - (u[1] + (w[2] * r[0] - w[0] * r[2])),
                           facc[3 * (size_t) s + 2] - (u[2] + (w[0] * r[1] - w[1] * r[0]))};
      for (int d = 0; d < 3; ++d)
        acc[3 * k + d] = R[3 * d] * a[0] + R[3 * d + 1] * a[1] + R[3 * d + 2] * a[2];
      phi[k] = fphi[s];
    }
    nmovers = 0.0;
    err_est = eall;
    energy_corr_local = corr_quiet;
    energy_corr_step = update->ntimestep;
    return true;
  }

  std::vector<double> mov;    // per local mover: stored index, mass, y (3)
  std::vector<int> qs;        // stored indices of my movers, and their positions y
  std::vector<double> qy;
  for (int k = 0; k < n; ++k) {
    const int i = mine[k];
    const double *yk = &y[3 * (size_t) k];
    if (is_mover[k]) {
      qs.push_back(sidx[k]);
      qy.insert(qy.end(), yk, yk + 3);
      mov.push_back(sidx[k]);
      mov.push_back(rmass ? rmass[i] : tmass[type[i]]);
      mov.insert(mov.end(), yk, yk + 3);
    }
  }
  MPI_Allreduce(&emax, &eall, 1, MPI_DOUBLE, MPI_MAX, world);

  // every mover on every rank, in stored order (the same sums on any number of ranks)
  std::vector<double> all;
  allgather_all(world, MPI_DOUBLE, mov, all);
  std::vector<int> order(nmov);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&all](int a, int b) { return all[5 * a] < all[5 * b]; });

  // movers of this rank: a walk of the stored tree at their current (reference-frame) position
  if (!tree_valid) {
    // after a restart: the tree of the stored field, from the stored positions and masses
    tree.build(ntotal, fx0.data(), fm.data());
    tree_valid = true;
  }
  const int nq = static_cast<int>(qs.size());
  std::vector<double> qa(3 * (size_t) nq), qp(nq);
  if (nq > 0) tree.evaluate_points(nq, qy.data(), qs.data(), qa.data(), qp.data());

  // the field of every local atom in the reference frame, corrected for the movers as sources,
  // then turned by R; the energy to first order in the residual offsets
  const double G = gset.G, e2 = gset.softening * gset.softening;
  double corr = 0.0;
  int iq = 0;
  for (int k = 0; k < n; ++k) {
    const int i = mine[k];
    const int s = sidx[k];
    const double m = rmass ? rmass[i] : tmass[type[i]];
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
    double da[3] = {0.0, 0.0, 0.0}, dph = 0.0;
    for (const int o : order) {
      const double *r = &all[5 * (size_t) o];
      const int sj = static_cast<int>(r[0]);
      if (sj == s) continue;
      pair_field(yk, r + 2, r[1], e2, da, dph);
      double ma[3] = {0.0, 0.0, 0.0}, mph = 0.0;
      pair_field(told, &fx0[3 * (size_t) sj], fm[sj], e2, ma, mph);
      for (int d = 0; d < 3; ++d) da[d] -= ma[d];
      dph -= mph;
    }
    for (int d = 0; d < 3; ++d) a[d] += G * da[d];
    ph += G * dph;
    if (!is_mover[k])
      for (int d = 0; d < 3; ++d) corr -= m * facc[3 * (size_t) s + d] * (yk[d] - x0[d]);
    corr += 0.5 * m * (ph - fphi[s]);
    for (int d = 0; d < 3; ++d) acc[3 * k + d] = a[d];
    phi[k] = ph;
  }
  if (momentum && gset.mode != rubble::gravity::Mode::direct) {
    // the same balance as after an evaluation, in the frame of the refresh (positions y about
    // its centre of mass): the movers' walks and corrections are not pairwise symmetric either
    std::vector<double> yc(y, y + 3 * (size_t) n), mk(n);
    for (int k = 0; k < n; ++k) {
      const int i = mine[k];
      mk[k] = rmass ? rmass[i] : tmass[type[i]];
      for (int d = 0; d < 3; ++d) yc[3 * (size_t) k + d] -= ref_com[d];
    }
    double ms[10] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0}, ms_all[10];
    rubble::gravity::mass_sums(n, yc.data(), mk.data(), ms);
    MPI_Allreduce(ms, ms_all, 10, MPI_DOUBLE, MPI_SUM, world);
    const rubble::gravity::MassBalance bal = rubble::gravity::mass_balance_from_sums(ms_all);
    double f6[6] = {0, 0, 0, 0, 0, 0}, f6_all[6];
    rubble::gravity::balance_sums(bal, n, yc.data(), mk.data(), acc.data(), nullptr, f6);
    MPI_Allreduce(f6, f6_all, 6, MPI_DOUBLE, MPI_SUM, world);
    rubble::gravity::balance_correct(bal, f6_all, n, yc.data(), acc.data(), nullptr);
  }
  // to the current axes
  for (int k = 0; k < n; ++k) {
    const double a[3] = {acc[3 * k], acc[3 * k + 1], acc[3 * k + 2]};
    for (int d = 0; d < 3; ++d)
      acc[3 * k + d] = R[3 * d] * a[0] + R[3 * d + 1] * a[1] + R[3 * d + 2] * a[2];
  }
  nmovers = nmov;
  err_est = eall;
  energy_corr_local = corr;
  energy_corr_step = update->ntimestep;
  return true;
}

/* ----------------------------------------------------------------------
   diagnostic (keyword check): the field applied this step against a fresh evaluation at the
   current positions, with a tree of its own so the stored one stays; RMS of the difference
   over the RMS field, and the largest difference over the RMS field
------------------------------------------------------------------------- */

void FixGravityTree::check_field()
{
  std::vector<double> used(acc), used_phi(phi), gx_keep(gx), gm_keep(gm);
  const double com_keep[3] = {com_all[0], com_all[1], com_all[2]};
  std::vector<int> gsrc_keep(gsrc), counts_keep(counts), displs_keep(displs);
  std::vector<double> stag_keep(stag);
  gather();
  rubble::gravity::Tree fresh(gset);
  fresh.build(ntotal, gx.data(), gm.data());
  const int lo = displs[comm->me], hi = lo + counts[comm->me];
  std::vector<char> tg(ntotal, 0);
  for (int s = 0; s < ntotal; ++s) tg[s] = gsrc[s] >= lo && gsrc[s] < hi;
  std::vector<double> fa(3 * (size_t) ntotal), fp(ntotal);
  fresh.evaluate(tg.data(), fa.data(), fp.data());
  balance(gx.data(), gm.data(), fa.data(), tg.data());
  double loc[3] = {0.0, 0.0, 0.0}, tot[3];
  for (int s = 0; s < ntotal; ++s) {
    if (!tg[s]) continue;
    const int k = gsrc[s] - lo;
    double d2 = 0.0, a2 = 0.0;
    for (int d = 0; d < 3; ++d) {
      d2 += (used[3 * k + d] - fa[3 * (size_t) s + d]) * (used[3 * k + d] - fa[3 * (size_t) s + d]);
      a2 += fa[3 * (size_t) s + d] * fa[3 * (size_t) s + d];
    }
    loc[0] += d2;
    loc[1] += a2;
    loc[2] = std::max(loc[2], d2);
  }
  MPI_Allreduce(loc, tot, 2, MPI_DOUBLE, MPI_SUM, world);
  double dmax = 0.0;
  MPI_Allreduce(&loc[2], &dmax, 1, MPI_DOUBLE, MPI_MAX, world);
  const double arms = tot[1] > 0.0 ? std::sqrt(tot[1] / ntotal) : 1.0;
  check_rms = tot[1] > 0.0 ? std::sqrt(tot[0] / tot[1]) : 0.0;
  check_max = std::sqrt(dmax) / arms;
  // the gathered arrays belong to the refresh: put them back
  gx.swap(gx_keep);
  gm.swap(gm_keep);
  gsrc.swap(gsrc_keep);
  counts.swap(counts_keep);
  displs.swap(displs_keep);
  stag.swap(stag_keep);
  // gather() found the same local atoms in the same order and reset their field: restore it
  acc.swap(used);
  phi.swap(used_phi);
  for (int d = 0; d < 3; ++d) com_all[d] = com_keep[d];
}

double FixGravityTree::current_energy()
{
  const bigint step = update->ntimestep;
  if (step == last_refresh || energy_corr_step != step) return energy;
  if (energy_step != step) {
    double c = 0.0;
    MPI_Allreduce(&energy_corr_local, &c, 1, MPI_DOUBLE, MPI_SUM, world);
    energy_now = energy + c;
    energy_step = step;
  }
  return energy_now;
}

/* ---------------------------------------------------------------------- */

double FixGravityTree::compute_scalar()
{
  return current_energy();
}

/* ---------------------------------------------------------------------- */

double FixGravityTree::compute_vector(int n)
{
  switch (n) {
    case 0:
      return current_energy();
    case 1:
      return time_last;
    case 2:
      return time_total;
    case 3:
      return nevals;
    case 4:
      return ncells_out;
    case 5:
      return treedepth_out;
    case 6:
      return inter_pp + inter_pc;
    case 7:
      return inter_pp;
    case 8:
      return inter_pc;
    case 9:
      return (double) ntotal;
    case 10:
      return inter_cc;
    case 11:
      return cpu_last;
    case 12:
      return nmovers;
    case 13:
      return err_est;
    case 14:
      return (double) steps_since;
    case 15:
      return check_rms;
    case 16:
      return check_max;
    case 17:
      return time_force;
    default:
      return 0.0;
  }
}

/* ----------------------------------------------------------------------
   restart: the schedule and, with every > 1, the stored field, so a restarted run reuses the
   same forces as an uninterrupted one
------------------------------------------------------------------------- */

void FixGravityTree::write_restart(FILE *fp)
{
  if (comm->me != 0) return;
  const bool keep = field_valid && (refresh_every > 1 || refresh_tol > 0.0);
  const size_t nf = keep ? (size_t) ntotal : 0;
  std::vector<double> list;
  list.reserve(9 + 8 * nf);
  list.push_back(RESTART_VERSION);
  list.push_back((double) last_refresh);
  list.push_back(energy);
  list.push_back(com_all[0]);
  list.push_back(com_all[1]);
  list.push_back(com_all[2]);
  list.push_back(time_total);
  list.push_back(nevals);
  list.push_back((double) nf);
  if (keep) {
    list.insert(list.end(), stag.begin(), stag.end());
    list.insert(list.end(), facc.begin(), facc.end());
    list.insert(list.end(), fphi.begin(), fphi.end());
    list.insert(list.end(), fx0.begin(), fx0.end());
    list.insert(list.end(), fm.begin(), fm.end());
  }
  const int size = static_cast<int>(list.size() * sizeof(double));
  fwrite(&size, sizeof(int), 1, fp);
  fwrite(list.data(), sizeof(double), list.size(), fp);
}

void FixGravityTree::restart(char *buf)
{
  const auto *list = reinterpret_cast<const double *>(buf);
  if (list[0] != RESTART_VERSION && list[0] != 1.0)
    error->all(FLERR,
               "fix gravity/tree: restart record version {} is not {}; re-create the "
               "restart file with this version",
               list[0], RESTART_VERSION);
  last_refresh = (bigint) list[1];
  energy = list[2];
  com_all[0] = list[3];
  com_all[1] = list[4];
  com_all[2] = list[5];
  time_total = list[6];
  nevals = list[7];
  const size_t nf = (size_t) list[8];
  field_valid = nf > 0;
  if (field_valid) {
    ntotal = static_cast<int>(nf);
    const double *p = list + 9;
    stag.assign(p, p + nf);
    p += nf;
    facc.assign(p, p + 3 * nf);
    p += 3 * nf;
    fphi.assign(p, p + nf);
    p += nf;
    fx0.assign(p, p + 3 * nf);
    p += 3 * nf;
    if (list[0] >= 2.0) {
      fm.assign(p, p + nf);
      set_reference();
    } else if (refresh_tol > 0.0) {
      field_valid = false;    // a version-1 record has no masses: evaluate afresh
    }
    tree_valid = false;
    fit_out.assign(nf, 0);
    fit_ref_valid = false;
  }
}

/* ---------------------------------------------------------------------- */

double FixGravityTree::memory_usage()
{
  double bytes = tree.memory_usage();
  bytes += sizeof(double) *
           (stag.capacity() + gx.capacity() + gm.capacity() + facc.capacity() + fphi.capacity() +
            fx0.capacity() + acc.capacity() + phi.capacity() + sacc.capacity() + sphi.capacity());
  bytes +=
      sizeof(int) * (gsrc.capacity() + mine.capacity() + counts.capacity() + displs.capacity()) +
      target.capacity();
  return bytes;
}
