/* ----------------------------------------------------------------------
   USER-RUBBLE: fix gravity/tree (Barnes-Hut self-gravity, and cell-cell interactions with local
   Taylor expansions in mode fmm). The fix parses its arguments, all-gathers the group, hands it
   to the gravity library (rubble_gravity_refresh.h: the tree and the reuse of the field between
   refreshes) and applies the field; see fix_gravity_tree.h and docs/fix_gravity_tree.md for the
   method, its accuracy and its limits.
------------------------------------------------------------------------- */

#include "fix_gravity_tree.h"

#include "rubble_gravity_refresh.h"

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

// The library's sums and concatenations over the ranks of the fix (rubble::gravity::Reduce)
class WorldReduce final : public rubble::gravity::Reduce {
 public:
  explicit WorldReduce(MPI_Comm c) : comm(c) {}
  void sum(double *v, int n) override { reduce(v, n, MPI_DOUBLE, MPI_SUM); }
  void sum(int *v, int n) override { reduce(v, n, MPI_INT, MPI_SUM); }
  void max(double *v, int n) override { reduce(v, n, MPI_DOUBLE, MPI_MAX); }
  void gather(const std::vector<double> &v, std::vector<double> &a) override
  {
    cat(v, a, MPI_DOUBLE);
  }
  void gather(const std::vector<int> &v, std::vector<int> &a) override { cat(v, a, MPI_INT); }
  // every rank's values, concatenated in rank order, on every rank
  template <class T> void cat(const std::vector<T> &mine, std::vector<T> &all, MPI_Datatype type)
  {
    int nprocs = 1;
    MPI_Comm_size(comm, &nprocs);
    std::vector<int> cnt(nprocs), dsp(nprocs, 0);
    const int n = static_cast<int>(mine.size());
    MPI_Allgather(&n, 1, MPI_INT, cnt.data(), 1, MPI_INT, comm);
    for (int p = 1; p < nprocs; ++p) dsp[p] = dsp[p - 1] + cnt[p - 1];
    all.resize(nprocs > 0 ? dsp[nprocs - 1] + cnt[nprocs - 1] : 0);
    MPI_Allgatherv(mine.data(), n, type, all.data(), cnt.data(), dsp.data(), type, comm);
  }

 private:
  MPI_Comm comm;
  void reduce(void *v, int n, MPI_Datatype t, MPI_Op op)
  {
    MPI_Allreduce(MPI_IN_PLACE, v, n, t, op, comm);
  }
};
}    // namespace

/* ---------------------------------------------------------------------- */

FixGravityTree::FixGravityTree(LAMMPS *lmp, int narg, char **arg) : Fix(lmp, narg, arg)
{
  rubble::gravity::Settings gs;           // tree: G, theta, order, mode, softening, ...
  rubble::gravity::RefreshSettings rs;    // reuse: every_max, movers, momentum (and tol)
  rs.cut = 0.1;                           // the fix's default mover_cut (the library's is 0)
  bool every_given = false;

  int iarg = 3;
  while (iarg < narg) {
    const std::string key = arg[iarg];
    if (iarg + 1 >= narg)
      error->all(FLERR,
                 "fix gravity/tree: keyword '{}' needs a value (fix ID group gravity/tree "
                 "[theta t] [order 0|2|3] [every k] [tol e] [every_max n] [movers f] [mover_cut f] "
                 "[check n] "
                 "[G g] [mode tree|fmm|direct] [soft eps|auto] [simd yes|no] [leaf n] [ngroup n]"
                 " [momentum yes|no])",
                 key);
    const char *val = arg[iarg + 1];
    const std::string v = val;
    // every error names the keyword's range and what it means, and the value given
    const auto bad = [&](const char *rule) {
      error->all(FLERR, "fix gravity/tree: {}, got {}", rule, v);
    };
    const auto num = [&] { return utils::numeric(FLERR, val, false, lmp); };
    const auto inum = [&] { return utils::inumeric(FLERR, val, false, lmp); };
    if (key == "theta") {
      gs.theta = num();
      if (!(gs.theta >= 0.0) || !std::isfinite(gs.theta)) bad("theta must be >= 0 (0 = exact)");
    } else if (key == "order") {
      gs.order = (v == "0" || v == "monopole")     ? 0
                 : (v == "2" || v == "quadrupole") ? 2
                 : (v == "3" || v == "octupole")   ? 3
                                                   : -1;
      if (gs.order < 0)
        error->all(FLERR,
                   "fix gravity/tree: order must be 0 (monopole), 2 (quadrupole) or 3 "
                   "(octupole), got '{}' (the dipole about the centre of mass vanishes, so "
                   "order 1 would be order 0)",
                   v);
    } else if (key == "every") {
      every_given = true;
      refresh_every = inum();
      if (refresh_every < 1) bad("every must be >= 1 (recompute the field every k steps)");
    } else if (key == "tol") {
      refresh_tol = num();
      if (!(refresh_tol >= 0.0) || !(refresh_tol < 1.0))
        bad("tol must be in [0, 1) (relative field error allowed before a refresh; 0 = off)");
    } else if (key == "every_max") {
      rs.every_max = inum();
      if (rs.every_max < 1) bad("every_max must be >= 1 (steps)");
    } else if (key == "movers") {
      rs.movers = num();
      if (!(rs.movers >= 0.0) || !(rs.movers <= 1.0))
        bad("movers must be in [0, 1] (fraction of the group re-evaluated before a refresh)");
    } else if (key == "mover_cut") {
      rs.cut = num();
      if (!(rs.cut >= 0.0) || !(rs.cut <= 1.0))
        bad("mover_cut must be in [0, 1] (share of tol x G M / L^2 that the movers' corrections "
            "left out may add to a field; 0 = every correction)");
    } else if (key == "check") {
      check_every = inum();
      if (check_every < 0) bad("check must be >= 0 (steps; 0 = off)");
    } else if (key == "G") {
      gs.G = num();
      if (!(gs.G > 0.0) || !std::isfinite(gs.G)) bad("G must be > 0");
    } else if (key == "mode") {
      if (v == "tree")
        gs.mode = rubble::gravity::Mode::tree;
      else if (v == "fmm")
        gs.mode = rubble::gravity::Mode::fmm;
      else if (v == "direct")
        gs.mode = rubble::gravity::Mode::direct;
      else
        error->all(FLERR, "fix gravity/tree: mode must be 'tree', 'fmm' or 'direct', got '{}'", v);
    } else if (key == "soft") {
      soft = v == "auto" ? -1.0 : num();
      if (v != "auto" && (!(soft >= 0.0) || !std::isfinite(soft)))
        bad("soft must be >= 0 or 'auto'");
    } else if (key == "momentum") {
      rs.momentum = utils::logical(FLERR, val, false, lmp) != 0;
    } else if (key == "simd") {
      gs.simd = utils::logical(FLERR, val, false, lmp) != 0;
    } else if (key == "leaf") {
      gs.leaf = inum();
      if (gs.leaf < 1 || gs.leaf > 1024) bad("leaf must be in [1, 1024]");
    } else if (key == "ngroup") {
      gs.ngroup = inum();
      if (gs.ngroup < 1 || gs.ngroup > 4096) bad("ngroup must be in [1, 4096]");
    } else {
      error->all(FLERR,
                 "fix gravity/tree: unknown keyword '{}' (known: theta, order, every, tol, "
                 "every_max, movers, mover_cut, check, G, mode, soft, simd, leaf, ngroup, "
                 "momentum)",
                 key);
    }
    iarg += 2;
  }
  if (refresh_tol > 0.0 && every_given && refresh_every > 1)
    error->all(FLERR,
               "fix gravity/tree: every {} and tol {} exclude each other (a fixed refresh "
               "interval or an error-controlled one); drop one of them",
               refresh_every, refresh_tol);
  rs.tol = refresh_tol;
  // leaf, ngroup (defaults per mode) and simd (only if this CPU has AVX2 and FMA) are resolved
  // by the library
  grav = std::make_unique<rubble::gravity::Refresh>(gs, rs);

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

void FixGravityTree::init()
{
  check_box();
  if (!atom->rmass_flag && !atom->mass)
    error->all(FLERR, "fix gravity/tree needs per-atom masses (rmass, e.g. atom_style sphere) or "
                      "per-type masses (mass command)");
  if (utils::strmatch(update->integrate_style, "^respa"))
    error->all(FLERR, "fix gravity/tree does not support run_style respa");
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
  rubble::gravity::Settings gs = grav->settings();
  gs.softening = eps;
  grav->set_settings(gs);
}

/* ---------------------------------------------------------------------- */

void FixGravityTree::setup(int vflag)
{
  post_force(vflag);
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
    if (grav->kept() && step >= last_refresh) fresh = !reuse();
  } else if (refresh_every > 1 && grav->kept()) {
    const bigint since = step - last_refresh;
    if (since > 0 && since < refresh_every && step % refresh_every != 0) fresh = !reuse();
  }
  if (fresh) evaluate();
  steps_since = step - last_refresh;
  if (check_every > 0 && !fresh && step % check_every == 0) check_field();

  double **x = atom->x;
  double **f = atom->f;
  const int n = static_cast<int>(mine.size());
  for (int k = 0; k < n; ++k) {
    const int i = mine[k];
    const double m = ml[k];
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
   my group atoms: local indices, positions and masses, contiguous for the library (every
   path writes the whole field of them, so acc and phi are only sized)
------------------------------------------------------------------------- */

void FixGravityTree::find_mine()
{
  double **x = atom->x;
  const double *rmass = atom->rmass, *tmass = atom->mass;
  const int *mask = atom->mask, *type = atom->type;
  const int nlocal = atom->nlocal;
  mine.clear();
  for (int i = 0; i < nlocal; ++i)
    if (mask[i] & groupbit) mine.push_back(i);
  const size_t n = mine.size();
  xl.resize(3 * n);
  ml.resize(n);
  for (size_t k = 0; k < n; ++k) {
    const int i = mine[k];
    for (int d = 0; d < 3; ++d) xl[3 * k + d] = x[i][d];
    ml[k] = rmass ? rmass[i] : tmass[type[i]];
  }
  acc.resize(3 * n);
  phi.resize(n);
}

/* ----------------------------------------------------------------------
   all-gather x, m, ID of my group atoms (find_mine); order by ID so that every rank count
   builds the same tree
------------------------------------------------------------------------- */

void FixGravityTree::gather(Gathered &g)
{
  const int n = static_cast<int>(mine.size());
  std::vector<double> send(5 * (size_t) n), recv;
  for (int k = 0; k < n; ++k) {
    std::copy(&xl[3 * (size_t) k], &xl[3 * (size_t) k] + 3, &send[5 * (size_t) k]);
    send[5 * k + 3] = ml[k];
    send[5 * k + 4] = (double) atom->tag[mine[k]];
  }
  WorldReduce(world).cat(send, recv, MPI_DOUBLE);
  const int ntotal = g.n = static_cast<int>(recv.size() / 5);
  // my atoms are [lo, lo + n) of the all-gathered buffer
  int lo = 0;
  MPI_Exscan(&n, &lo, 1, MPI_INT, MPI_SUM, world);
  g.lo = comm->me == 0 ? 0 : lo;

  // Order by atom ID. IDs are usually dense (1..N), and then a placement by ID is O(N); sparse
  // IDs fall back to a sort. Either way the order is the same on every rank.
  std::vector<int> &gsrc = g.src;
  gsrc.resize(ntotal);
  double tmin = std::numeric_limits<double>::max(), tmax = -tmin;
  for (int s = 0; s < ntotal; ++s) {
    tmin = std::min(tmin, recv[5 * (size_t) s + 4]);
    tmax = std::max(tmax, recv[5 * (size_t) s + 4]);
  }
  if (ntotal > 0 && tmax - tmin < 4.0 * ntotal) {
    std::vector<int> slot((size_t) (tmax - tmin) + 1, -1);
    for (int s = 0; s < ntotal; ++s) slot[(size_t) (recv[5 * (size_t) s + 4] - tmin)] = s;
    int s = 0;
    for (const int r : slot)
      if (r >= 0) gsrc[s++] = r;
  } else {
    std::iota(gsrc.begin(), gsrc.end(), 0);
    std::sort(gsrc.begin(), gsrc.end(), [&recv](int a, int b) {
      return recv[5 * (size_t) a + 4] < recv[5 * (size_t) b + 4];
    });
  }
  g.tag.resize(ntotal);
  g.x.resize(3 * (size_t) ntotal);
  g.m.resize(ntotal);
  g.target.resize(ntotal);
  double mtot = 0.0, cm[3] = {0.0, 0.0, 0.0};
  for (int s = 0; s < ntotal; ++s) {
    const double *r = &recv[5 * (size_t) gsrc[s]];
    std::copy(r, r + 3, &g.x[3 * (size_t) s]);
    g.m[s] = r[3];
    g.tag[s] = r[4];
    g.target[s] = gsrc[s] >= g.lo && gsrc[s] < g.lo + n;
    mtot += r[3];
    for (int d = 0; d < 3; ++d) cm[d] += r[3] * r[d];
  }
  for (int d = 0; d < 3; ++d) g.com[d] = mtot > 0.0 ? cm[d] / mtot : 0.0;
}

/* ----------------------------------------------------------------------
   gather, hand the group to the library, take back the field of my atoms, and reduce energy,
   timings and interaction counts
------------------------------------------------------------------------- */

void FixGravityTree::evaluate()
{
  const double t0 = MPI_Wtime();
  const std::clock_t c0 = std::clock();
  find_mine();
  gather(grp);
  const int ntotal = grp.n;
  sacc.resize(3 * (size_t) ntotal);
  sphi.resize(ntotal);
  WorldReduce red(world);
  // the field is kept (by atom ID, on every rank, so it follows atoms that change ranks) for
  // the steps until the next refresh
  const bool keep = refresh_every > 1 || refresh_tol > 0.0;
  const rubble::gravity::Interactions nint = grav->refresh(
      ntotal, grp.x.data(), grp.m.data(), grp.target.data(), sacc.data(), sphi.data(), keep, red);
  double elocal = 0.0;
  for (int s = 0; s < ntotal; ++s) {
    if (!grp.target[s]) continue;
    const int k = grp.src[s] - grp.lo;
    std::copy(&sacc[3 * (size_t) s], &sacc[3 * (size_t) s] + 3, &acc[3 * (size_t) k]);
    phi[k] = sphi[s];
  }
  for (size_t k = 0; k < mine.size(); ++k) elocal += 0.5 * ml[k] * phi[k];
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
  ncells_out = (double) grav->tree().ncells();
  treedepth_out = (double) grav->tree().depth();
  std::copy(grp.com, grp.com + 3, com_all);
  last_refresh = update->ntimestep;
  energy_step = -1;
  energy_corr_step = -1;
}

/* ----------------------------------------------------------------------
   the stored index (position in grp.tag) of every atom of `mine` into sidx, -1 where the atom
   was not stored. The indices of the last call are checked against the tags first, in one
   sequential pass: atoms change places only when they are sorted or migrate, so the binary
   searches run only then (they cost as much as the rest of a reuse step on an 18,000-particle
   body).
------------------------------------------------------------------------- */

void FixGravityTree::stored_indices()
{
  const tagint *tag = atom->tag;
  const std::vector<double> &stag = grp.tag;
  const int n = static_cast<int>(mine.size());
  const int ns = static_cast<int>(stag.size());
  bool same = static_cast<int>(sidx.size()) == n;
  for (int k = 0; same && k < n; ++k) {
    const int si = sidx[k];
    same = si >= 0 && si < ns && stag[si] == (double) tag[mine[k]];
  }
  if (same) return;
  sidx.assign(n, -1);
  for (int k = 0; k < n; ++k) {
    const double t = (double) tag[mine[k]];
    const auto it = std::lower_bound(stag.begin(), stag.end(), t);
    if (it != stag.end() && *it == t) sidx[k] = static_cast<int>(it - stag.begin());
  }
}

/* ----------------------------------------------------------------------
   between refreshes: the kept field, as it is (every k) or carried along with the group's
   rigid motion and corrected for its movers (tol; docs/fix_gravity_tree.md, "Error-controlled
   refresh"). false (on every rank) when the library says the field must be recomputed.
------------------------------------------------------------------------- */

bool FixGravityTree::reuse()
{
  find_mine();
  stored_indices();
  WorldReduce red(world);
  const int n = static_cast<int>(mine.size());
  const bigint step = update->ntimestep;
  if (refresh_tol > 0.0) {
    const rubble::gravity::Reuse r = grav->reuse(n, sidx.data(), xl.data(), ml.data(),
                                                 step - last_refresh, acc.data(), phi.data(), red);
    if (!r.ok) return false;
    nmovers = r.movers;
    err_est = r.estimate;
    energy_corr_local = r.denergy;
  } else if (!grav->frozen(n, sidx.data(), xl.data(), ml.data(), acc.data(), phi.data(),
                           energy_corr_local, red)) {
    return false;
  }
  energy_corr_step = step;
  return true;
}

/* ----------------------------------------------------------------------
   diagnostic (keyword check): the field applied this step against a fresh evaluation at the
   current positions, with a tree of its own so the kept one stays; RMS of the difference over
   the RMS field, and the largest difference over the RMS field
------------------------------------------------------------------------- */

void FixGravityTree::check_field()
{
  Gathered now;
  gather(now);
  std::vector<double> applied(3 * (size_t) now.n, 0.0);
  for (int s = 0; s < now.n; ++s)
    if (now.target[s])
      std::copy(&acc[3 * (size_t) (now.src[s] - now.lo)],
                &acc[3 * (size_t) (now.src[s] - now.lo)] + 3, &applied[3 * (size_t) s]);
  WorldReduce red(world);
  grav->check(now.n, now.x.data(), now.m.data(), now.target.data(), applied.data(), check_rms,
              check_max, red);
}

/* ---------------------------------------------------------------------- */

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
  if (n < 0 || n >= NVECTOR) return 0.0;
  if (n == 0) return current_energy();
  // clang-format off
  const double v[NVECTOR] = {0.0, time_last, time_total, nevals, ncells_out, treedepth_out,
                             inter_pp + inter_pc, inter_pp, inter_pc, (double) grp.n, inter_cc,
                             cpu_last, nmovers, err_est, (double) steps_since, check_rms,
                             check_max, time_force};
  // clang-format on
  return v[n];
}

/* ----------------------------------------------------------------------
   restart: the schedule and, with every > 1 or tol, the kept field, so a restarted run reuses
   the same forces as an uninterrupted one
------------------------------------------------------------------------- */

void FixGravityTree::write_restart(FILE *fp)
{
  if (comm->me != 0) return;
  const bool keep = grav->kept() && (refresh_every > 1 || refresh_tol > 0.0);
  const size_t nf = keep ? (size_t) grav->nkept() : 0;
  std::vector<double> list;
  list.reserve(9 + 9 * nf);
  list.push_back(RESTART_VERSION);
  list.push_back((double) last_refresh);
  list.push_back(energy);
  list.insert(list.end(), com_all, com_all + 3);
  list.push_back(time_total);
  list.push_back(nevals);
  list.push_back((double) nf);
  if (keep) {
    list.insert(list.end(), grp.tag.begin(), grp.tag.end());
    for (const auto *v : {&grav->kept_acc(), &grav->kept_phi(), &grav->kept_x(), &grav->kept_m()})
      list.insert(list.end(), v->begin(), v->end());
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
  std::copy(list + 3, list + 6, com_all);
  time_total = list[6];
  nevals = list[7];
  const int nf = static_cast<int>(list[8]);
  grav->forget();
  if (nf == 0) return;
  // ID (1), acc (3), phi (1), x (3) and, from version 2, m (1) per particle
  const double *p = list + 9;
  grp.n = nf;
  grp.tag.assign(p, p + nf);
  const double *fa = p + nf, *fp = fa + 3 * nf, *fx = fp + nf, *fmass = fx + 3 * nf;
  // a version-1 record has no masses: mode tol evaluates afresh
  if (list[0] >= 2.0)
    grav->restore(nf, fa, fp, fx, fmass);
  else if (refresh_tol == 0.0)
    grav->restore(nf, fa, fp, fx, nullptr);
}

/* ---------------------------------------------------------------------- */

double FixGravityTree::memory_usage()
{
  double bytes = grav->memory_usage();
  bytes += sizeof(double) *
           (grp.tag.capacity() + grp.x.capacity() + grp.m.capacity() + xl.capacity() +
            ml.capacity() + acc.capacity() + phi.capacity() + sacc.capacity() + sphi.capacity());
  bytes += sizeof(int) * (grp.src.capacity() + mine.capacity() + sidx.capacity()) +
           grp.target.capacity();
  return bytes;
}
