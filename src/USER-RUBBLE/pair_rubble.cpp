/* ----------------------------------------------------------------------
   USER-RUBBLE: pair_style rubble (see pair_rubble.h and docs/pair_rubble.md).
------------------------------------------------------------------------- */

#include "pair_rubble.h"

#include "atom.h"
#include "comm.h"
#include "compute.h"
#include "error.h"
#include "fix_rubble_history.h"
#include "force.h"
#include "memory.h"
#include "modify.h"
#include "neigh_list.h"
#include "neighbor.h"
#include "output.h"
#include "update.h"
#include "utils.h"

#include <cmath>
#include <cstring>

using namespace LAMMPS_NS;
using namespace RubbleContact;

static const char HISTORY_ID[] = "RUBBLE_HISTORY";

/* ----------------------------------------------------------------------
   the batch: columns of what the laws read and return, one entry per touching pair
------------------------------------------------------------------------- */

namespace {
// Contacts per batch: the columns a step without output touches (about 50) then fill 25 kB,
// which stays in the L1 cache between the three passes. A multiple of 8, so that a padded batch
// fills whole SIMD vectors of any width up to 8 doubles.
constexpr int BATCH = 64;

// clang-format off
enum BatchColumn {
  // gathered, in the orientation of the neighbour list (i, j)
  C_DX, C_DY, C_DZ,                   // x_i - x_j
  C_RSQ,                              // |x_i - x_j|^2
  C_RI, C_RJ, C_MI, C_MJ,             // radii and masses
  C_DVX, C_DVY, C_DVZ,                // v_j - v_i
  C_WIX, C_WIY, C_WIZ,                // spin of i
  C_WJX, C_WJY, C_WJZ,                // spin of j
  C_SIGN,                             // +1 if i has the smaller id (i is "a"), -1 otherwise
  C_HIST,                             // NHIST columns of springs, in and out (orientation a, b)
  C_KN = C_HIST + NHIST,              // coefficients of the type pair (Coeffs, in its order),
  C_KS, C_INV_KS, C_GN, C_GS, C_MU_S, //   filled once if all type pairs are alike
  C_BETA, C_COH, C_MU_R, C_MU_T, C_ROLL,
  C_NGATHER,                          // the columns above are inputs (copied when padding)
  // results, in the orientation (i, j)
  C_FX = C_NGATHER, C_FY, C_FZ,       // force on i
  C_TIX, C_TIY, C_TIZ,                // torque on i
  C_TJX, C_TJY, C_TJZ,                // torque on j
  C_DELTA,                            // overlap
  C_RARE,                             // > 0: evaluate again with the exact kernel
  C_ENERGY,                           // DETAILED and SETUP kernels only
  // DETAILED and SETUP kernels only, for compute rubble/contacts, orientation (a, b)
  C_NX, C_NY, C_NZ, C_LA, C_FN, C_FN_TOTAL, C_FTX, C_FTY, C_FTZ, C_MRX, C_MRY, C_MRZ,
  C_MTX, C_MTY, C_MTZ, C_AREA, C_FLAGS,
  NCOLUMN
};
// clang-format on

// What a kernel computes: STEP advances the springs and returns forces and torques; DETAILED
// also the energy and what compute rubble/contacts records; SETUP is DETAILED without advancing
// the springs (the setup of a run).
enum KernelMode { STEP, DETAILED, SETUP };
}    // namespace

struct PairRubble::ContactBatch {
  alignas(64) double col[NCOLUMN][BATCH];
  int i[BATCH], j[BATCH], e[BATCH];    // atoms and neighbour-list entry of each contact
};

/* ---------------------------------------------------------------------- */

PairRubble::PairRubble(LAMMPS *lmp) :
    Pair(lmp), params(nullptr), maxrad(nullptr), minmass(nullptr), tau_min(0.0), tau_kn(0.0),
    overlap_warn(0.03), overlap_stop(0.10), dt_warn_steps(30.0), dt_stop_steps(10.0),
    check_every(1), overlap_warned(0), fix_history(nullptr), records_at(-1), erased_local(0.0),
    lhist(nullptr), ltouch(nullptr), loffset(nullptr), list_built(-1), lhist_max(0), loffset_max(0),
    batch(nullptr), rare_batch(nullptr), coeffs(nullptr), coeffs_ready(false),
    coeffs_uniform(false), any_rolling(false), any_cohesive(false)
{
  single_enable = 0;    // forces depend on contact history
  restartinfo = 1;
  finitecutflag = 1;              // the cutoff is set by the atoms' radii
  no_virial_fdotr_compute = 1;    // torques and history: tally per contact
  centroidstressflag = CENTROID_SAME;
  born_matrix_enable = 0;
}

/* ---------------------------------------------------------------------- */

PairRubble::~PairRubble()
{
  if (copymode) return;
  if (allocated) {
    memory->destroy(setflag);
    memory->destroy(cutsq);
    memory->destroy(params);
    delete[] maxrad;
    delete[] minmass;
  }
  memory->destroy(lhist);
  memory->destroy(ltouch);
  memory->destroy(loffset);
  delete batch;
  delete rare_batch;
  delete[] coeffs;
  if (modify && modify->get_fix_by_id(HISTORY_ID)) modify->delete_fix(HISTORY_ID);
}

/* ----------------------------------------------------------------------
   after a neighbour-list rebuild: size the working copy and fill it from the per-atom store
------------------------------------------------------------------------- */

void PairRubble::working_from_store()
{
  const int inum = list->inum;
  const int *ilist = list->ilist;
  const int *numneigh = list->numneigh;
  int **firstneigh = list->firstneigh;
  const tagint *tag = atom->tag;
  FixRubbleHistory *store = fix_history;

  if (inum > loffset_max) {
    loffset_max = inum + inum / 4 + 16;
    memory->destroy(loffset);
    memory->create(loffset, loffset_max, "pair:loffset");
  }
  int total = 0;
  for (int ii = 0; ii < inum; ++ii) {
    loffset[ii] = total;
    total += numneigh[ilist[ii]];
  }
  if (total > lhist_max) {
    lhist_max = total + total / 4 + 16;
    memory->destroy(lhist);
    memory->destroy(ltouch);
    memory->create(lhist, (bigint) lhist_max * NHIST, "pair:lhist");
    memory->create(ltouch, lhist_max, "pair:ltouch");
  }
  for (int ii = 0; ii < inum; ++ii) {
    const int i = ilist[ii];
    const int *jlist = firstneigh[i];
    const int jnum = numneigh[i];
    const int e0 = loffset[ii];
    const bool any = store->npartner[i] > 0;
    for (int jj = 0; jj < jnum; ++jj) {
      const int e = e0 + jj;
      const double *h = any ? store->find(i, tag[jlist[jj] & NEIGHMASK]) : nullptr;
      if (h) {
        ltouch[e] = 1;
        for (int s = 0; s < NHIST; ++s) lhist[(bigint) e * NHIST + s] = h[s];
      } else {
        ltouch[e] = 0;
      }
    }
  }
  list_built = neighbor->lastcall;
}

/* ----------------------------------------------------------------------
   copy the working history into the per-atom store (both atoms of a contact, if local)
------------------------------------------------------------------------- */

void PairRubble::store_from_working()
{
  FixRubbleHistory *store = fix_history;
  if (!store || list_built < 0 || !list) return;
  const int nlocal = atom->nlocal;
  const tagint *tag = atom->tag;
  for (int i = 0; i < nlocal; ++i) store->npartner[i] = 0;
  const int inum = list->inum;
  const int *ilist = list->ilist;
  const int *numneigh = list->numneigh;
  int **firstneigh = list->firstneigh;
  for (int ii = 0; ii < inum; ++ii) {
    const int i = ilist[ii];
    const int *jlist = firstneigh[i];
    const int jnum = numneigh[i];
    const int e0 = loffset[ii];
    for (int jj = 0; jj < jnum; ++jj) {
      const int e = e0 + jj;
      if (!ltouch[e]) continue;
      const int j = jlist[jj] & NEIGHMASK;
      const double *h = lhist + (bigint) e * NHIST;
      double *hi = store->find_or_add(i, tag[j]);
      for (int s = 0; s < NHIST; ++s) hi[s] = h[s];
      if (j < nlocal) {
        double *hj = store->find_or_add(j, tag[i]);
        for (int s = 0; s < NHIST; ++s) hj[s] = h[s];
      }
    }
  }
}

/* ----------------------------------------------------------------------
   number of contacts of each local atom, from the working copy
------------------------------------------------------------------------- */

void PairRubble::count_contacts(double *per_atom)
{
  const int nlocal = atom->nlocal;
  for (int i = 0; i < nlocal; ++i) per_atom[i] = 0.0;
  if (list_built < 0 || !list) return;
  const int inum = list->inum;
  for (int ii = 0; ii < inum; ++ii) {
    const int i = list->ilist[ii];
    const int *jlist = list->firstneigh[i];
    const int jnum = list->numneigh[i];
    for (int jj = 0; jj < jnum; ++jj) {
      if (!ltouch[loffset[ii] + jj]) continue;
      per_atom[i] += 1.0;
      const int j = jlist[jj] & NEIGHMASK;
      if (j < nlocal) per_atom[j] += 1.0;
    }
  }
}

/* ---------------------------------------------------------------------- */

void PairRubble::allocate()
{
  allocated = 1;
  const int n = atom->ntypes + 1;
  memory->create(setflag, n, n, "pair:setflag");
  memory->create(cutsq, n, n, "pair:cutsq");
  memory->create(params, n, n, "pair:params");
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) setflag[i][j] = 0;
  maxrad = new double[n];
  minmass = new double[n];
}

/* ----------------------------------------------------------------------
   pair_style rubble [overlap_warn f] [overlap_stop f] [dt_warn n] [dt_stop n] [check_every n]
------------------------------------------------------------------------- */

void PairRubble::settings(int narg, char **arg)
{
  int iarg = 0;
  while (iarg < narg) {
    const std::string key = arg[iarg];
    if (iarg + 2 > narg) error->all(FLERR, "pair_style rubble: keyword {} needs a value", key);
    if (key == "overlap_warn") {
      overlap_warn = utils::numeric(FLERR, arg[iarg + 1], false, lmp);
      if (overlap_warn <= 0.0)
        error->all(FLERR, "pair_style rubble: overlap_warn must be > 0, got {}", arg[iarg + 1]);
    } else if (key == "overlap_stop") {
      overlap_stop = utils::numeric(FLERR, arg[iarg + 1], false, lmp);
      if (overlap_stop <= 0.0)
        error->all(FLERR, "pair_style rubble: overlap_stop must be > 0, got {}", arg[iarg + 1]);
    } else if (key == "dt_warn") {
      dt_warn_steps = utils::numeric(FLERR, arg[iarg + 1], false, lmp);
      if (dt_warn_steps < 0.0)
        error->all(FLERR, "pair_style rubble: dt_warn must be >= 0, got {}", arg[iarg + 1]);
    } else if (key == "dt_stop") {
      dt_stop_steps = utils::numeric(FLERR, arg[iarg + 1], false, lmp);
      if (dt_stop_steps < 0.0)
        error->all(FLERR, "pair_style rubble: dt_stop must be >= 0, got {}", arg[iarg + 1]);
    } else if (key == "check_every") {
      check_every = utils::inumeric(FLERR, arg[iarg + 1], false, lmp);
      if (check_every < 1)
        error->all(FLERR, "pair_style rubble: check_every must be >= 1, got {}", arg[iarg + 1]);
    } else {
      error->all(FLERR,
                 "pair_style rubble: unknown keyword {} (expected overlap_warn, overlap_stop, "
                 "dt_warn, dt_stop or check_every)",
                 key);
    }
    iarg += 2;
  }
  if (overlap_warn > overlap_stop)
    error->all(FLERR, "pair_style rubble: overlap_warn ({}) must not exceed overlap_stop ({})",
               overlap_warn, overlap_stop);
}

/* ----------------------------------------------------------------------
   pair_coeff I J kn V mu_s V beta V c V [ks V | ks_ratio V] [eps_n V] [eps_s V]
              [mu_r V] [mu_t V]
------------------------------------------------------------------------- */

void PairRubble::coeff(int narg, char **arg)
{
  if (narg < 2)
    error->all(FLERR, "pair_coeff rubble: expected I J followed by keyword/value pairs");
  if (!allocated) allocate();

  int ilo, ihi, jlo, jhi;
  utils::bounds(FLERR, arg[0], 1, atom->ntypes, ilo, ihi, error);
  utils::bounds(FLERR, arg[1], 1, atom->ntypes, jlo, jhi, error);

  Params p{};
  p.eps_n = 0.55;
  p.eps_s = 0.55;
  p.mu_r = 1.3;
  p.mu_t = 1.05;
  double ks = -1.0, ks_ratio = 2.0 / 7.0;
  bool have_kn = false, have_mu = false, have_beta = false, have_c = false;

  for (int iarg = 2; iarg < narg; iarg += 2) {
    const std::string key = arg[iarg];
    if (iarg + 2 > narg) error->all(FLERR, "pair_coeff rubble: keyword {} needs a value", key);
    const double val = utils::numeric(FLERR, arg[iarg + 1], false, lmp);
    if (key == "kn") {
      if (!(val > 0.0)) error->all(FLERR, "pair_coeff rubble: kn must be > 0, got {}", val);
      p.kn = val;
      have_kn = true;
    } else if (key == "mu_s") {
      if (val < 0.0) error->all(FLERR, "pair_coeff rubble: mu_s must be >= 0, got {}", val);
      p.mu_s = val;
      have_mu = true;
    } else if (key == "beta") {
      if (val < 0.0 || val > 1.0)
        error->all(FLERR,
                   "pair_coeff rubble: beta must be in (0, 1] (or 0 to switch rolling, twisting "
                   "and cohesion off), got {}",
                   val);
      p.beta = val;
      have_beta = true;
    } else if (key == "c") {
      if (val < 0.0) error->all(FLERR, "pair_coeff rubble: cohesion c must be >= 0, got {}", val);
      p.coh = val;
      have_c = true;
    } else if (key == "ks") {
      if (!(val > 0.0)) error->all(FLERR, "pair_coeff rubble: ks must be > 0, got {}", val);
      ks = val;
    } else if (key == "ks_ratio") {
      if (!(val > 0.0)) error->all(FLERR, "pair_coeff rubble: ks_ratio must be > 0, got {}", val);
      ks_ratio = val;
    } else if (key == "eps_n") {
      if (!(val > 0.0) || val > 1.0)
        error->all(FLERR, "pair_coeff rubble: eps_n must be in (0, 1], got {}", val);
      p.eps_n = val;
    } else if (key == "eps_s") {
      if (!(val > 0.0) || val > 1.0)
        error->all(FLERR, "pair_coeff rubble: eps_s must be in (0, 1], got {}", val);
      p.eps_s = val;
    } else if (key == "mu_r") {
      if (val < 0.0) error->all(FLERR, "pair_coeff rubble: mu_r must be >= 0, got {}", val);
      p.mu_r = val;
    } else if (key == "mu_t") {
      if (val < 0.0) error->all(FLERR, "pair_coeff rubble: mu_t must be >= 0, got {}", val);
      p.mu_t = val;
    } else {
      error->all(FLERR,
                 "pair_coeff rubble: unknown keyword {} (expected kn, mu_s, beta, c, ks, "
                 "ks_ratio, eps_n, eps_s, mu_r or mu_t)",
                 key);
    }
  }
  if (!have_kn) error->all(FLERR, "pair_coeff rubble: missing required keyword kn");
  if (!have_mu) error->all(FLERR, "pair_coeff rubble: missing required keyword mu_s");
  if (!have_beta) error->all(FLERR, "pair_coeff rubble: missing required keyword beta");
  if (!have_c) error->all(FLERR, "pair_coeff rubble: missing required keyword c");
  if (p.coh > 0.0 && p.beta == 0.0)
    error->all(FLERR,
               "pair_coeff rubble: cohesion c = {} needs beta > 0 (it acts over the area "
               "4 (beta R)^2)",
               p.coh);
  p.ks = (ks > 0.0) ? ks : ks_ratio * p.kn;
  p.derive();

  int count = 0;
  for (int i = ilo; i <= ihi; ++i)
    for (int j = MAX(jlo, i); j <= jhi; ++j) {
      set_params(i, j, p);
      setflag[i][j] = 1;
      ++count;
    }
  if (count == 0) error->all(FLERR, "pair_coeff rubble: no type pairs match {} {}", arg[0], arg[1]);
}

/* ---------------------------------------------------------------------- */

void PairRubble::set_params(int i, int j, const Params &p)
{
  params[i][j] = p;
  params[j][i] = p;
}

/* ---------------------------------------------------------------------- */

void PairRubble::init_style()
{
  if (!atom->radius_flag || !atom->rmass_flag || !atom->omega_flag || !atom->torque_flag)
    error->all(FLERR, "pair_style rubble requires atom attributes radius, rmass, omega and torque "
                      "(use atom_style sphere)");
  if (!comm->ghost_velocity)
    error->all(FLERR,
               "pair_style rubble needs velocities of ghost atoms: add `comm_modify vel yes`");
  if (force->newton_pair)
    error->all(FLERR,
               "pair_style rubble requires newton_pair off (`newton off` or `newton on off`): "
               "each atom of a contact keeps the contact's history, which needs no reverse "
               "communication");
  if (force->pair != this)
    error->all(FLERR, "pair_style rubble cannot be a sub-style of pair hybrid");

  neighbor->add_request(this, NeighConst::REQ_SIZE);
  contacts_computes.clear();    // computes register again in their init()
  overlap_warned = 0;

  fix_history = dynamic_cast<FixRubbleHistory *>(modify->get_fix_by_id(HISTORY_ID));
  if (!fix_history)
    fix_history = dynamic_cast<FixRubbleHistory *>(
        modify->add_fix(std::string(HISTORY_ID) + " all rubble/history"));
  if (!fix_history) error->all(FLERR, "pair_style rubble: could not create its history fix");
  fix_history->pair = this;
  list_built = -1;         // the working copy is refilled from the store at the first force call
  coeffs_ready = false;    // coefficients may have changed; init_one mixes them after this

  // Largest radius and smallest mass of each type: the first sets the neighbour cutoff, the
  // second the collision time of the lightest contact.
  const int nt = atom->ntypes;
  std::vector<double> rloc(nt + 1, 0.0), mloc(nt + 1, HUGE_VAL);
  int bad = 0;
  for (int i = 0; i < atom->nlocal; ++i) {
    const int t = atom->type[i];
    if (!(atom->radius[i] > 0.0) || !(atom->rmass[i] > 0.0)) bad = 1;
    rloc[t] = MAX(rloc[t], atom->radius[i]);
    mloc[t] = MIN(mloc[t], atom->rmass[i]);
  }
  int anybad = 0;
  MPI_Allreduce(&bad, &anybad, 1, MPI_INT, MPI_MAX, world);
  if (anybad)
    error->all(FLERR, "pair_style rubble: every atom needs radius > 0 and mass > 0 (check `set ... "
                      "diameter` and `set ... density`)");
  MPI_Allreduce(rloc.data(), maxrad, nt + 1, MPI_DOUBLE, MPI_MAX, world);
  MPI_Allreduce(mloc.data(), minmass, nt + 1, MPI_DOUBLE, MPI_MIN, world);
}

/* ---------------------------------------------------------------------- */

double PairRubble::init_one(int i, int j)
{
  if (!setflag[i][j]) {
    // Mixing: stiffnesses as springs in series of the two materials (harmonic mean),
    // dimensionless coefficients and cohesion as geometric means.
    const Params &a = params[i][i], &b = params[j][j];
    Params p{};
    p.kn = 2.0 * a.kn * b.kn / (a.kn + b.kn);
    p.ks = 2.0 * a.ks * b.ks / (a.ks + b.ks);
    p.mu_s = std::sqrt(a.mu_s * b.mu_s);
    p.beta = std::sqrt(a.beta * b.beta);
    p.coh = std::sqrt(a.coh * b.coh);
    p.eps_n = std::sqrt(a.eps_n * b.eps_n);
    p.eps_s = std::sqrt(a.eps_s * b.eps_s);
    p.mu_r = std::sqrt(a.mu_r * b.mu_r);
    p.mu_t = std::sqrt(a.mu_t * b.mu_t);
    p.derive();
    set_params(i, j, p);
  }

  // Time-step check on the stiffest, lightest contact of this type pair.
  if (minmass[i] < HUGE_VAL && minmass[j] < HUGE_VAL) {
    const Params &p = params[i][j];
    const double mstar = minmass[i] * minmass[j] / (minmass[i] + minmass[j]);
    const double tau = collision_time(mstar, p.kn, p.eps_n);
    if (i == 1 && j == 1) tau_min = 0.0;
    if (tau_min == 0.0 || tau < tau_min) {
      tau_min = tau;
      tau_kn = p.kn;
    }
    if (i == atom->ntypes && j == atom->ntypes) {
      const double dt = update->dt;
      const double steps = tau_min / dt;
      if (steps < dt_stop_steps)
        error->all(FLERR,
                   "pair_style rubble: timestep {:.4g} s resolves the collision time tau = "
                   "{:.4g} s of the stiffest, lightest contact with only {:.3g} steps (dt_stop "
                   "{:.3g}); use dt <= {:.4g} s (tau/50) or soften k_N",
                   dt, tau_min, steps, dt_stop_steps, tau_min / 50.0);
      if (steps < dt_warn_steps && comm->me == 0)
        error->warning(FLERR,
                       "pair_style rubble: timestep {:.4g} s gives only {:.3g} steps per "
                       "collision time tau = {:.4g} s; restitution and overlaps are accurate "
                       "at dt <= {:.4g} s (tau/50)",
                       dt, steps, tau_min, tau_min / 50.0);
    }
  }
  return maxrad[i] + maxrad[j];
}

/* ---------------------------------------------------------------------- */

void PairRubble::compute(int eflag, int vflag)
{
  ev_init(eflag, vflag);

  double **x = atom->x;
  double **f = atom->f;
  double **torque = atom->torque;
  const int nlocal = atom->nlocal;
  const bigint step = update->ntimestep;
  FixRubbleHistory *store = fix_history;

  // During the setup of a run the springs are not advanced (the step they belong to is over).
  // If the atoms still sit where the last forces were computed (a continued or restarted run),
  // those forces are reused, so that the run continues exactly as if it had not stopped.
  const bool setup = update->setupflag != 0;
  const bool advance = !setup;
  bool reuse = false;
  if (setup) {
    int mine = store->saved_forces_match(nlocal, x, step) ? 1 : 0, all = 0;
    MPI_Allreduce(&mine, &all, 1, MPI_INT, MPI_MIN, world);
    reuse = all != 0;
  }
  const bool apply = !reuse;

  bool record = false;
  for (auto *c : contacts_computes) record = record || setup || c->matchstep(step);
  if (record) records.clear();

  double maxratio = 0.0, kn_needed = 0.0;
  int nonfinite = 0;

  if (neighbor->lastcall != list_built || !lhist) working_from_store();
  if (!batch) batch = new ContactBatch();
  if (!coeffs_ready) prepare_coeffs();

  if (evflag) {
    if (record)
      contact_loop<1, 1>(advance, apply, maxratio, kn_needed, nonfinite);
    else
      contact_loop<1, 0>(advance, apply, maxratio, kn_needed, nonfinite);
  } else {
    if (record)
      contact_loop<0, 1>(advance, apply, maxratio, kn_needed, nonfinite);
    else
      contact_loop<0, 0>(advance, apply, maxratio, kn_needed, nonfinite);
  }

  if (reuse) store->restore_forces(nlocal, f, torque);
  // The forces are kept for the setup of a following run: needed after the last step of this
  // run and on steps that write a restart file (whose history must then be current, too).
  const bool restart_now = output->restart_flag && output->next_restart == step;
  if (restart_now || step == update->laststep || setup)
    store->save_forces(nlocal, f, torque, x, step);
  if (restart_now) store_from_working();
  if (record) records_at = step;

  if (setup || step % check_every == 0) check_run_state(maxratio, kn_needed, nonfinite);
}

/* ---------------------------------------------------------------------- */

double PairRubble::erased_energy()
{
  double all = 0.0;
  MPI_Allreduce(&erased_local, &all, 1, MPI_DOUBLE, MPI_SUM, world);
  return all;
}

/* ----------------------------------------------------------------------
   per type pair coefficients in the form the kernel reads, and which kernel the scene needs
------------------------------------------------------------------------- */

void PairRubble::prepare_coeffs()
{
  const int n = atom->ntypes + 1;
  delete[] coeffs;
  coeffs = new Coeffs[n * n];
  any_rolling = any_cohesive = false;
  coeffs_uniform = true;
  const Coeffs &first = coeffs[n + 1];
  for (int i = 1; i < n; ++i)
    for (int j = 1; j < n; ++j) {
      const Params &p = params[i][j];
      coeffs[i * n + j] = coeffs_of(p);
      any_rolling = any_rolling || p.rolling;
      any_cohesive = any_cohesive || p.cohesive;
      if (i > 1 || j > 1)
        coeffs_uniform = coeffs_uniform && memcmp(&coeffs[i * n + j], &first, sizeof(Coeffs)) == 0;
    }
  // With one set of coefficients the columns are filled here, once, and never gathered.
  if (coeffs_uniform) {
    const double *c = &first.kn;
    for (int s = 0; s < C_NGATHER - C_KN; ++s)
      for (int k = 0; k < BATCH; ++k) batch->col[C_KN + s][k] = c[s];
  }
  coeffs_ready = true;
}

namespace {
// One lane of the batched kernel: contact k of the batch. It is a function of its own so that
// its locals are introduced by inlining, after the simd loop has been lowered, and become
// vector registers rather than per-lane arrays in memory.
template <int ROLLING, int COHESIVE, int MODE, int EXACT>
RUBBLE_INLINE double evaluate_lane(double (*__restrict col)[BATCH], int k, double dt)
{
  constexpr bool ADVANCE = MODE != SETUP;
  constexpr bool DETAIL = MODE != STEP;
  // Swap into the canonical orientation a -> b (a = smaller id). Negating a difference and
  // choosing between two values are exact, so a contact that straddles two processors
  // gets bit-identical inputs on both, whichever of its atoms is i there.
  const double sg = col[C_SIGN][k];
  const bool ifirst = sg > 0.0;
  ContactState c;
  c.dx = {-sg * col[C_DX][k], -sg * col[C_DY][k], -sg * col[C_DZ][k]};
  c.rsq = col[C_RSQ][k];
  // (load both, then choose: a conditional load would be a branch)
  const double ri = col[C_RI][k], rj = col[C_RJ][k], mi = col[C_MI][k], mj = col[C_MJ][k];
  c.ra = ifirst ? ri : rj;
  c.rb = ifirst ? rj : ri;
  c.ma = ifirst ? mi : mj;
  c.mb = ifirst ? mj : mi;
  c.dv = {sg * col[C_DVX][k], sg * col[C_DVY][k], sg * col[C_DVZ][k]};
  const Vec3 wi = {col[C_WIX][k], col[C_WIY][k], col[C_WIZ][k]};
  const Vec3 wj = {col[C_WJX][k], col[C_WJY][k], col[C_WJZ][k]};
  c.wa = select(ifirst, wi, wj);
  c.wb = select(ifirst, wj, wi);

  const Coeffs p = {col[C_KN][k],   col[C_KS][k],   col[C_INV_KS][k], col[C_GN][k],
                    col[C_GS][k],   col[C_MU_S][k], col[C_BETA][k],   col[C_COH][k],
                    col[C_MU_R][k], col[C_MU_T][k], col[C_ROLL][k]};
  Springs h = {
      {col[C_HIST + H_SLIDE][k], col[C_HIST + H_SLIDE + 1][k], col[C_HIST + H_SLIDE + 2][k]},
      {col[C_HIST + H_ROLL][k], col[C_HIST + H_ROLL + 1][k], col[C_HIST + H_ROLL + 2][k]},
      col[C_HIST + H_TWIST][k]};

  Geometry g;
  Result r;
  evaluate_contact<ROLLING != 0, COHESIVE != 0, ADVANCE, DETAIL, EXACT != 0>(p, c, dt, h, g, r);

  col[C_HIST + H_SLIDE][k] = h.slide.x;
  col[C_HIST + H_SLIDE + 1][k] = h.slide.y;
  col[C_HIST + H_SLIDE + 2][k] = h.slide.z;
  if (ROLLING) {
    col[C_HIST + H_ROLL][k] = h.roll.x;
    col[C_HIST + H_ROLL + 1][k] = h.roll.y;
    col[C_HIST + H_ROLL + 2][k] = h.roll.z;
    col[C_HIST + H_TWIST][k] = h.twist;
  }

  // back to the orientation (i, j)
  const Vec3 fi = sg * r.f;
  const Vec3 ti = select(ifirst, r.ta, r.tb);
  const Vec3 tj = select(ifirst, r.tb, r.ta);
  col[C_FX][k] = fi.x;
  col[C_FY][k] = fi.y;
  col[C_FZ][k] = fi.z;
  col[C_TIX][k] = ti.x;
  col[C_TIY][k] = ti.y;
  col[C_TIZ][k] = ti.z;
  col[C_TJX][k] = tj.x;
  col[C_TJY][k] = tj.y;
  col[C_TJZ][k] = tj.z;
  col[C_DELTA][k] = g.delta;
  if (!EXACT) col[C_RARE][k] = r.rare;

  if (DETAIL) {
    col[C_ENERGY][k] = r.energy;
    col[C_NX][k] = g.n.x;
    col[C_NY][k] = g.n.y;
    col[C_NZ][k] = g.n.z;
    col[C_LA][k] = g.la;
    col[C_FN][k] = r.fn;
    col[C_FN_TOTAL][k] = r.fn_total;
    col[C_FTX][k] = r.ft.x;
    col[C_FTY][k] = r.ft.y;
    col[C_FTZ][k] = r.ft.z;
    col[C_MRX][k] = r.mr.x;
    col[C_MRY][k] = r.mr.y;
    col[C_MRZ][k] = r.mr.z;
    col[C_MTX][k] = r.mt.x;
    col[C_MTY][k] = r.mt.y;
    col[C_MTZ][k] = r.mt.z;
    col[C_AREA][k] = r.area;
    col[C_FLAGS][k] =
        (r.slide ? CAP_SLIDE : 0) + (r.roll ? CAP_ROLL : 0) + (r.twist ? CAP_TWIST : 0);
  }
  return fi.x + fi.y + fi.z + ti.x + ti.y + ti.z;
}
}    // namespace

/* ----------------------------------------------------------------------
   evaluate the contact laws over a batch, one SIMD lane per contact (see KernelMode). Returns
   the sum of all forces and torques (finite unless a contact blew up).
------------------------------------------------------------------------- */

template <int ROLLING, int COHESIVE, int MODE, int EXACT>
double PairRubble::evaluate_batch(ContactBatch *b, int nb, double dt)
{
  double (*__restrict col)[BATCH] = b->col;
  double check = 0.0;
#pragma omp simd reduction(+ : check)
  for (int k = 0; k < nb; ++k) check += evaluate_lane<ROLLING, COHESIVE, MODE, EXACT>(col, k, dt);
  return check;
}

/* ----------------------------------------------------------------------
   the kernel for this scene: rolling/cohesion compiled in only where some type pair has them
------------------------------------------------------------------------- */

PairRubble::BatchKernel PairRubble::select_kernel(int mode, bool exact) const
{
  // (SETUP does not advance the springs, so it never needs the exact kernel)
  static const BatchKernel fast[3][3] = {
      {&PairRubble::evaluate_batch<0, 0, STEP, 0>, &PairRubble::evaluate_batch<0, 0, DETAILED, 0>,
       &PairRubble::evaluate_batch<0, 0, SETUP, 0>},
      {&PairRubble::evaluate_batch<1, 0, STEP, 0>, &PairRubble::evaluate_batch<1, 0, DETAILED, 0>,
       &PairRubble::evaluate_batch<1, 0, SETUP, 0>},
      {&PairRubble::evaluate_batch<1, 1, STEP, 0>, &PairRubble::evaluate_batch<1, 1, DETAILED, 0>,
       &PairRubble::evaluate_batch<1, 1, SETUP, 0>}};
  static const BatchKernel full[3][2] = {
      {&PairRubble::evaluate_batch<0, 0, STEP, 1>, &PairRubble::evaluate_batch<0, 0, DETAILED, 1>},
      {&PairRubble::evaluate_batch<1, 0, STEP, 1>, &PairRubble::evaluate_batch<1, 0, DETAILED, 1>},
      {&PairRubble::evaluate_batch<1, 1, STEP, 1>, &PairRubble::evaluate_batch<1, 1, DETAILED, 1>}};
  const int kind = any_cohesive ? 2 : (any_rolling ? 1 : 0);
  if (!exact) return fast[kind][mode];
  return mode == SETUP ? nullptr : full[kind][mode];
}

/* ----------------------------------------------------------------------
   the contact loop, compiled once for each combination of energy/virial tally and contact
   recording, so that steps without output carry neither branch nor the recorded quantities.
   The neighbour list is walked in batches of up to BATCH touching pairs: gather, evaluate,
   scatter. Forces are added in neighbour-list order, as a plain loop would add them.
------------------------------------------------------------------------- */

template <int EVFLAG, int RECORD>
void PairRubble::contact_loop(bool advance, bool apply, double &maxratio, double &kn_needed,
                              int &nonfinite)
{
  const int nall = atom->nlocal + atom->nghost;
  if (nall == 0 || list->inum == 0) return;
  // LAMMPS stores per-atom 3-vectors contiguously: index the flat arrays directly
  const double *const xf = atom->x[0];
  const double *const vf = atom->v[0];
  const double *const wf = atom->omega[0];
  double *const ff = atom->f[0];
  double *const tf = atom->torque[0];
  const double *radius = atom->radius;
  const double *rmass = atom->rmass;
  const int *type = atom->type;
  const tagint *tag = atom->tag;
  const int nlocal = atom->nlocal;
  const int ntp = atom->ntypes + 1;
  const double dt = update->dt;
  const bool eflag_any = eflag_either != 0;

  const int inum = list->inum;
  const int *ilist = list->ilist;
  const int *numneigh = list->numneigh;
  int **firstneigh = list->firstneigh;

  const int mode = !advance ? SETUP : ((RECORD || (EVFLAG && eflag_any)) ? DETAILED : STEP);
  const BatchKernel kernel = select_kernel(mode, false);
  const BatchKernel exact_kernel = select_kernel(mode, true);
  double (*col)[BATCH] = batch->col;
  int *bi = batch->i, *bj = batch->j, *be = batch->e;
  // Local copies of the members: the byte stores into ltouch may alias anything, and would
  // otherwise make the compiler reload every member after each of them.
  double *const hist = lhist;
  unsigned char *const touch = ltouch;
  const int *const offset = loffset;
  const Coeffs *const ctab = coeffs;
  const bool gather_coeffs = !coeffs_uniform;
  double erased = 0.0;
  double check = 0.0;

  int ii = 0, jj = 0;
  while (ii < inum) {
    // ---- find the next touching pairs. Whether a pair touches is close to a coin toss in a
    // dense packing, so it does not steer a branch: each pair is written into the next slot,
    // which is kept (nb advances) only if the pair touches. Only a contact that begins or ends
    // branches (not touching: end a contact that existed).
    int nb = 0;
    while (ii < inum) {
      const int i = ilist[ii];
      const double xi = xf[3 * i], yi = xf[3 * i + 1], zi = xf[3 * i + 2];
      const double ri = radius[i];
      const int *jlist = firstneigh[i];
      const int jnum = numneigh[i];
      const int e0 = offset[ii];
      for (; jj < jnum && nb < BATCH; ++jj) {
        const int j = jlist[jj] & NEIGHMASK;
        const double delx = xi - xf[3 * j];
        const double dely = yi - xf[3 * j + 1];
        const double delz = zi - xf[3 * j + 2];
        const double rsq = delx * delx + dely * dely + delz * delz;
        const double rj = radius[j];
        const double radsum = ri + rj;
        const int e = e0 + jj;
        const bool touching = rsq < radsum * radsum;
        if (touching != (touch[e] != 0)) {
          double *h = hist + (bigint) e * NHIST;
          if (touching) {
            touch[e] = 1;
            for (int s = 0; s < NHIST; ++s) h[s] = 0.0;
          } else {
            // the contact has just ended; its history is erased. Count it once: on the
            // processor of its smaller id if it straddles two.
            touch[e] = 0;
            if (j < nlocal || tag[i] < tag[j])
              erased += spring_energy(params[type[i]][type[j]], ri, rj, h);
          }
        }
        const int k = nb;
        col[C_DX][k] = delx;
        col[C_DY][k] = dely;
        col[C_DZ][k] = delz;
        col[C_RSQ][k] = rsq;
        col[C_RI][k] = ri;
        col[C_RJ][k] = rj;
        bi[k] = i;
        bj[k] = j;
        be[k] = e;
        nb += touching;
      }
      if (jj < jnum) break;    // the batch is full inside this atom's neighbours
      ++ii;
      jj = 0;
    }
    if (nb == 0) break;

    // ---- gather the rest of what the laws read, for the touching pairs only
    for (int k = 0; k < nb; ++k) {
      const int i = bi[k];
      const int j = bj[k];
      const tagint itag = tag[i], jtag = tag[j];
      if (itag == jtag)
        error->one(FLERR, "pair_style rubble: atom {} touches its own periodic image", itag);
      col[C_MI][k] = rmass[i];
      col[C_MJ][k] = rmass[j];
      col[C_DVX][k] = vf[3 * j] - vf[3 * i];
      col[C_DVY][k] = vf[3 * j + 1] - vf[3 * i + 1];
      col[C_DVZ][k] = vf[3 * j + 2] - vf[3 * i + 2];
      col[C_WIX][k] = wf[3 * i];
      col[C_WIY][k] = wf[3 * i + 1];
      col[C_WIZ][k] = wf[3 * i + 2];
      col[C_WJX][k] = wf[3 * j];
      col[C_WJY][k] = wf[3 * j + 1];
      col[C_WJZ][k] = wf[3 * j + 2];
      col[C_SIGN][k] = itag < jtag ? 1.0 : -1.0;
      const double *h = hist + (bigint) be[k] * NHIST;
      for (int s = 0; s < NHIST; ++s) col[C_HIST + s][k] = h[s];
      if (gather_coeffs) {
        const double *c = &ctab[type[i] * ntp + type[j]].kn;
        for (int s = 0; s < C_NGATHER - C_KN; ++s) col[C_KN + s][k] = c[s];
      }
    }

    // ---- evaluate; a partly filled batch is padded with copies of its last contact, so that
    // every contact runs through the same vector code (no scalar remainder loop)
    const int nbpad = (nb + 7) & ~7;
    for (int c = 0; c < C_NGATHER; ++c)
      for (int k = nb; k < nbpad; ++k) col[c][k] = col[c][nb - 1];
    check += (this->*kernel)(batch, nbpad, dt);

    // ---- the few contacts the fast kernel flagged (a spring turned by more than ~3 mrad in
    // the step, an extreme spring length) are evaluated again by the exact kernel, from the
    // springs as stored (the working copy is written only in the scatter below)
    double nrare = 0.0;
    for (int k = 0; k < nb; ++k) nrare += col[C_RARE][k];
    if (nrare > 0.0 && exact_kernel) {
      if (!rare_batch) rare_batch = new ContactBatch();
      double (*rc)[BATCH] = rare_batch->col;
      int m = 0;
      for (int k = 0; k < nb; ++k) {
        if (col[C_RARE][k] == 0.0) continue;
        for (int c = 0; c < C_NGATHER; ++c) rc[c][m] = col[c][k];
        const double *h = hist + (bigint) be[k] * NHIST;
        for (int s = 0; s < NHIST; ++s) rc[C_HIST + s][m] = h[s];
        rare_batch->i[m++] = k;
      }
      const int mpad = (m + 7) & ~7;
      for (int c = 0; c < C_NGATHER; ++c)
        for (int q = m; q < mpad; ++q) rc[c][q] = rc[c][m - 1];
      check += (this->*exact_kernel)(rare_batch, mpad, dt);
      for (int q = 0; q < m; ++q) {
        const int k = rare_batch->i[q];
        for (int s = 0; s < NHIST; ++s) col[C_HIST + s][k] = rc[C_HIST + s][q];
        for (int c = C_NGATHER; c < NCOLUMN; ++c) col[c][k] = rc[c][q];
      }
    }

    // ---- scatter. The force and torque of i are summed in registers while the contacts of one
    // i follow each other (the same additions in the same order as into memory).
    int iacc = -1;
    double fi[3] = {0.0, 0.0, 0.0}, ti[3] = {0.0, 0.0, 0.0};
    for (int k = 0; k < nb; ++k) {
      const int i = bi[k];
      const int j = bj[k];
      const double fx = col[C_FX][k], fy = col[C_FY][k], fz = col[C_FZ][k];
      if (apply) {
        if (i != iacc) {
          if (iacc >= 0)
            for (int d = 0; d < 3; ++d) {
              ff[3 * iacc + d] = fi[d];
              tf[3 * iacc + d] = ti[d];
            }
          iacc = i;
          for (int d = 0; d < 3; ++d) {
            fi[d] = ff[3 * i + d];
            ti[d] = tf[3 * i + d];
          }
        }
        fi[0] += fx;
        fi[1] += fy;
        fi[2] += fz;
        ti[0] += col[C_TIX][k];
        ti[1] += col[C_TIY][k];
        ti[2] += col[C_TIZ][k];
        if (j < nlocal) {
          ff[3 * j] -= fx;
          ff[3 * j + 1] -= fy;
          ff[3 * j + 2] -= fz;
          tf[3 * j] += col[C_TJX][k];
          tf[3 * j + 1] += col[C_TJY][k];
          tf[3 * j + 2] += col[C_TJZ][k];
        }
      }
      if (advance) {
        double *h = hist + (bigint) be[k] * NHIST;
        for (int s = 0; s < NHIST; ++s) h[s] = col[C_HIST + s][k];
      }

      const double rmin = MIN(col[C_RI][k], col[C_RJ][k]);
      const double delta = col[C_DELTA][k];
      if (delta > maxratio * rmin) {
        maxratio = delta / rmin;
        kn_needed = col[C_KN][k] * maxratio / 0.01;
      }

      if (EVFLAG)
        ev_tally_xyz(i, j, nlocal, 0, eflag_any ? col[C_ENERGY][k] : 0.0, 0.0, fx, fy, fz,
                     col[C_DX][k], col[C_DY][k], col[C_DZ][k]);

      if (RECORD && (j < nlocal || tag[i] < tag[j])) {
        const double sg = col[C_SIGN][k];
        const int a = sg > 0.0 ? i : j;
        const int b = sg > 0.0 ? j : i;
        const double la = col[C_LA][k];
        const double n[3] = {col[C_NX][k], col[C_NY][k], col[C_NZ][k]};
        const double area = col[C_AREA][k];
        const double fn_total = col[C_FN_TOTAL][k];
        const int flags = static_cast<int>(col[C_FLAGS][k]);
        const double rec[NSTORE] = {(double) tag[a],
                                    (double) tag[b],
                                    xf[3 * a] + la * n[0],
                                    xf[3 * a + 1] + la * n[1],
                                    xf[3 * a + 2] + la * n[2],
                                    n[0],
                                    n[1],
                                    n[2],
                                    delta,
                                    col[C_FN][k],
                                    fn_total,
                                    col[C_FTX][k],
                                    col[C_FTY][k],
                                    col[C_FTZ][k],
                                    col[C_MRX][k],
                                    col[C_MRY][k],
                                    col[C_MRZ][k],
                                    col[C_MTX][k],
                                    col[C_MTY][k],
                                    col[C_MTZ][k],
                                    area,
                                    area > 0.0 ? fn_total / area : 0.0,
                                    (flags & CAP_SLIDE) ? 1.0 : 0.0,
                                    (flags & CAP_ROLL) ? 1.0 : 0.0,
                                    (flags & CAP_TWIST) ? 1.0 : 0.0,
                                    sg * fx,
                                    sg * fy,
                                    sg * fz,
                                    (double) atom->mask[a],
                                    (double) atom->mask[b]};
        records.insert(records.end(), rec, rec + NSTORE);
      }
    }
    if (iacc >= 0)
      for (int d = 0; d < 3; ++d) {
        ff[3 * iacc + d] = fi[d];
        tf[3 * iacc + d] = ti[d];
      }
  }
  erased_local += erased;
  if (!std::isfinite(check)) nonfinite = 1;
}

/* ----------------------------------------------------------------------
   collective checks: non-finite forces, overlaps against the warning and stop limits
------------------------------------------------------------------------- */

void PairRubble::check_run_state(double maxratio, double kn_needed, int nonfinite)
{
  double in[3] = {maxratio, kn_needed, (double) nonfinite}, out[3];
  MPI_Allreduce(in, out, 3, MPI_DOUBLE, MPI_MAX, world);
  const bigint step = update->ntimestep;
  const double dt_for_kn =
      (tau_kn > 0.0 && out[1] > 0.0) ? tau_min / 50.0 * std::sqrt(tau_kn / out[1]) : 0.0;
  if (out[2] > 0.0)
    error->all(FLERR,
               "pair_style rubble: non-finite contact force at step {}: the run has blown up. "
               "The time step {:.4g} s is likely too large for the contacts (tau = {:.4g} s; "
               "use dt <= {:.4g} s = tau/50) or the start overlaps too much",
               step, update->dt, tau_min, tau_min / 50.0);
  if (out[0] > overlap_stop)
    error->all(FLERR,
               "pair_style rubble: overlap reached {:.3g}% of the smaller radius at step {}, "
               "above the stop limit {:.3g}% (pair_style rubble overlap_stop). Stiffen the "
               "contacts: k_N = {:.4g} N/m keeps overlaps near 1%, with dt <= {:.4g} s",
               100.0 * out[0], step, 100.0 * overlap_stop, out[1], dt_for_kn);
  if (out[0] > overlap_warn && !overlap_warned) {
    overlap_warned = 1;
    if (comm->me == 0)
      error->warning(FLERR,
                     "pair_style rubble: overlap reached {:.3g}% of the smaller radius at step "
                     "{} (warning limit {:.3g}%); k_N = {:.4g} N/m would keep it near 1% (with "
                     "dt <= {:.4g} s)",
                     100.0 * out[0], step, 100.0 * overlap_warn, out[1], dt_for_kn);
  }
}

/* ---------------------------------------------------------------------- */

void PairRubble::write_restart_settings(FILE *fp)
{
  const double s[4] = {overlap_warn, overlap_stop, dt_warn_steps, dt_stop_steps};
  fwrite(s, sizeof(double), 4, fp);
  fwrite(&check_every, sizeof(int), 1, fp);
}

/* ---------------------------------------------------------------------- */

void PairRubble::read_restart_settings(FILE *fp)
{
  double s[4];
  if (comm->me == 0) {
    utils::sfread(FLERR, s, sizeof(double), 4, fp, nullptr, error);
    utils::sfread(FLERR, &check_every, sizeof(int), 1, fp, nullptr, error);
  }
  MPI_Bcast(s, 4, MPI_DOUBLE, 0, world);
  MPI_Bcast(&check_every, 1, MPI_INT, 0, world);
  overlap_warn = s[0];
  overlap_stop = s[1];
  dt_warn_steps = s[2];
  dt_stop_steps = s[3];
}

/* ---------------------------------------------------------------------- */

static constexpr int NPARAM = 9;

void PairRubble::write_restart(FILE *fp)
{
  write_restart_settings(fp);
  for (int i = 1; i <= atom->ntypes; ++i)
    for (int j = i; j <= atom->ntypes; ++j) {
      fwrite(&setflag[i][j], sizeof(int), 1, fp);
      if (setflag[i][j]) {
        const Params &p = params[i][j];
        const double v[NPARAM] = {p.kn,    p.ks,    p.mu_s, p.beta, p.coh,
                                  p.eps_n, p.eps_s, p.mu_r, p.mu_t};
        fwrite(v, sizeof(double), NPARAM, fp);
      }
    }
}

/* ---------------------------------------------------------------------- */

void PairRubble::read_restart(FILE *fp)
{
  read_restart_settings(fp);
  allocate();
  const int me = comm->me;
  for (int i = 1; i <= atom->ntypes; ++i)
    for (int j = i; j <= atom->ntypes; ++j) {
      if (me == 0) utils::sfread(FLERR, &setflag[i][j], sizeof(int), 1, fp, nullptr, error);
      MPI_Bcast(&setflag[i][j], 1, MPI_INT, 0, world);
      if (setflag[i][j]) {
        double v[NPARAM];
        if (me == 0) utils::sfread(FLERR, v, sizeof(double), NPARAM, fp, nullptr, error);
        MPI_Bcast(v, NPARAM, MPI_DOUBLE, 0, world);
        Params p{};
        p.kn = v[0];
        p.ks = v[1];
        p.mu_s = v[2];
        p.beta = v[3];
        p.coh = v[4];
        p.eps_n = v[5];
        p.eps_s = v[6];
        p.mu_r = v[7];
        p.mu_t = v[8];
        p.derive();
        set_params(i, j, p);
      }
    }
}

/* ----------------------------------------------------------------------
   named per-type-pair coefficients, for fixes that reuse the normal law (walls)
------------------------------------------------------------------------- */

void *PairRubble::extract(const char *name, int &dim)
{
  dim = 0;
  if (strcmp(name, "tau_min") == 0) return (void *) &tau_min;
  return nullptr;
}

/* ---------------------------------------------------------------------- */

double PairRubble::memory_usage()
{
  return (double) records.capacity() * sizeof(double);
}
