/* ----------------------------------------------------------------------
   USER-RUBBLE: contact-history store of pair_style rubble (see header).
------------------------------------------------------------------------- */

#include "fix_rubble_history.h"

#include "atom.h"
#include "comm.h"
#include "error.h"
#include "memory.h"
#include "neigh_list.h"
#include "neighbor.h"

#include <cstring>

using namespace LAMMPS_NS;
using namespace FixConst;

static constexpr int INITIAL_PARTNERS = 12;

/* ---------------------------------------------------------------------- */

FixRubbleHistory::FixRubbleHistory(LAMMPS *lmp, int narg, char **arg) :
    Fix(lmp, narg, arg), npartner(nullptr), partner(nullptr), hist(nullptr), lastf(nullptr),
    maxpartner(INITIAL_PARTNERS), nhist(RubbleContact::NHIST), saved_step(-1),
    nhist_file(RubbleContact::NHIST), nmax(0), list(nullptr), lhist(nullptr), ltouch(nullptr),
    lorient(nullptr), loffset(nullptr), list_built(-1), lhist_max(0), loffset_max(0)
{
  if (narg != 3) error->all(FLERR, "Illegal fix {} command: takes no arguments", style);
  restart_global = 1;
  restart_peratom = 1;
  create_attribute = 1;
  maxexchange_dynamic = 1;
  update_maxexchange();

  grow_arrays(atom->nmax);
  atom->add_callback(Atom::GROW);
  atom->add_callback(Atom::RESTART);
  for (int i = 0; i < atom->nmax; ++i) set_arrays(i);
}

/* ---------------------------------------------------------------------- */

FixRubbleHistory::~FixRubbleHistory()
{
  atom->delete_callback(id, Atom::GROW);
  atom->delete_callback(id, Atom::RESTART);
  memory->destroy(npartner);
  memory->destroy(partner);
  memory->destroy(hist);
  memory->destroy(lastf);
  memory->destroy(lhist);
  memory->destroy(ltouch);
  memory->destroy(lorient);
  memory->destroy(loffset);
}

/* ---------------------------------------------------------------------- */

int FixRubbleHistory::setmask()
{
  return PRE_EXCHANGE | POST_RUN;
}

/* ----------------------------------------------------------------------
   atoms may migrate or be sorted next: bring the per-atom store up to date
------------------------------------------------------------------------- */

void FixRubbleHistory::pre_exchange()
{
  store_from_working();
}

void FixRubbleHistory::setup_pre_exchange()
{
  // nothing: the store was brought up to date at the end of the previous run (post_run), and
  // commands issued between runs may have reordered atoms under the old neighbour list
}

void FixRubbleHistory::post_run()
{
  store_from_working();
}

/* ----------------------------------------------------------------------
   the pair's force call: align the working copy with its neighbour list
------------------------------------------------------------------------- */

void FixRubbleHistory::sync_working(NeighList *l)
{
  if (l != list) list_built = -1;
  list = l;
  if (neighbor->lastcall != list_built || !lhist) working_from_store();
}

/* ----------------------------------------------------------------------
   after a neighbour-list rebuild: size the working copy and fill it from the per-atom store
------------------------------------------------------------------------- */

void FixRubbleHistory::working_from_store()
{
  const int inum = list->inum;
  const int *ilist = list->ilist;
  const int *numneigh = list->numneigh;
  int **firstneigh = list->firstneigh;
  const tagint *tag = atom->tag;

  if (inum > loffset_max) {
    loffset_max = inum + inum / 4 + 16;
    memory->destroy(loffset);
    memory->create(loffset, loffset_max, "rubble/history:loffset");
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
    memory->destroy(lorient);
    memory->create(lhist, (bigint) lhist_max * nhist, "rubble/history:lhist");
    memory->create(ltouch, lhist_max, "rubble/history:ltouch");
    memory->create(lorient, lhist_max, "rubble/history:lorient");
  }
  for (int ii = 0; ii < inum; ++ii) {
    const int i = ilist[ii];
    const int *jlist = firstneigh[i];
    const int jnum = numneigh[i];
    const int e0 = loffset[ii];
    const bool any = npartner[i] > 0;
    const tagint itag = tag[i];
    for (int jj = 0; jj < jnum; ++jj) {
      const int e = e0 + jj;
      const tagint jtag = tag[jlist[jj] & NEIGHMASK];
      lorient[e] = (itag < jtag ? ORIENT_FIRST : 0) | (itag == jtag ? ORIENT_SELF : 0);
      const double *h = any ? find(i, jtag) : nullptr;
      if (h) {
        ltouch[e] = 1;
        for (int s = 0; s < nhist; ++s) lhist[(bigint) e * nhist + s] = h[s];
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

void FixRubbleHistory::store_from_working()
{
  if (list_built < 0 || !list) return;
  const int nlocal = atom->nlocal;
  const tagint *tag = atom->tag;
  for (int i = 0; i < nlocal; ++i) npartner[i] = 0;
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
      const double *h = lhist + (bigint) e * nhist;
      double *hi = find_or_add(i, tag[j]);
      for (int s = 0; s < nhist; ++s) hi[s] = h[s];
      if (j < nlocal) {
        double *hj = find_or_add(j, tag[i]);
        for (int s = 0; s < nhist; ++s) hj[s] = h[s];
      }
    }
  }
}

/* ----------------------------------------------------------------------
   number of contacts of each local atom, from the working copy
------------------------------------------------------------------------- */

void FixRubbleHistory::count_contacts(double *per_atom) const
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

void FixRubbleHistory::update_maxexchange()
{
  maxexchange = 1 + maxpartner * (1 + nhist) + NSAVE;
}

/* ---------------------------------------------------------------------- */

void FixRubbleHistory::grow_arrays(int nmax_new)
{
  memory->grow(npartner, nmax_new, "rubble/history:npartner");
  memory->grow(partner, (bigint) nmax_new * maxpartner, "rubble/history:partner");
  memory->grow(hist, (bigint) nmax_new * maxpartner * nhist, "rubble/history:hist");
  memory->grow(lastf, (bigint) nmax_new * NSAVE, "rubble/history:lastf");
  for (int i = nmax; i < nmax_new; ++i) npartner[i] = 0;
  nmax = nmax_new;
}

/* ----------------------------------------------------------------------
   raise the per-atom capacity, keeping every stored contact
------------------------------------------------------------------------- */

void FixRubbleHistory::grow_partners(int newmax)
{
  tagint *p2 = nullptr;
  double *h2 = nullptr;
  memory->create(p2, (bigint) nmax * newmax, "rubble/history:partner");
  memory->create(h2, (bigint) nmax * newmax * nhist, "rubble/history:hist");
  for (int i = 0; i < nmax; ++i) {
    const int n = npartner[i];
    if (n == 0) continue;
    memcpy(p2 + (bigint) i * newmax, partner + (bigint) i * maxpartner, n * sizeof(tagint));
    memcpy(h2 + (bigint) i * newmax * nhist, hist + (bigint) i * maxpartner * nhist,
           (size_t) n * nhist * sizeof(double));
  }
  memory->destroy(partner);
  memory->destroy(hist);
  partner = p2;
  hist = h2;
  maxpartner = newmax;
  update_maxexchange();
}

/* ---------------------------------------------------------------------- */

double *FixRubbleHistory::find_or_add(int i, tagint t)
{
  double *h = find(i, t);
  if (h) return h;
  if (npartner[i] == maxpartner) grow_partners(maxpartner + maxpartner / 2 + 4);
  const int k = npartner[i]++;
  partner[(bigint) i * maxpartner + k] = t;
  h = hist + ((bigint) i * maxpartner + k) * nhist;
  for (int s = 0; s < nhist; ++s) h[s] = 0.0;
  return h;
}

/* ---------------------------------------------------------------------- */

void FixRubbleHistory::save_forces(int nlocal, double **f, double **torque, double **x, bigint step)
{
  for (int i = 0; i < nlocal; ++i) {
    double *s = lastf + (bigint) i * NSAVE;
    s[0] = f[i][0];
    s[1] = f[i][1];
    s[2] = f[i][2];
    s[3] = torque[i][0];
    s[4] = torque[i][1];
    s[5] = torque[i][2];
    s[6] = x[i][0];
    s[7] = x[i][1];
    s[8] = x[i][2];
  }
  saved_step = step;
}

/* ---------------------------------------------------------------------- */

bool FixRubbleHistory::saved_forces_match(int nlocal, double **x, bigint step) const
{
  if (saved_step != step) return false;
  for (int i = 0; i < nlocal; ++i) {
    const double *s = lastf + (bigint) i * NSAVE;
    if (s[6] != x[i][0] || s[7] != x[i][1] || s[8] != x[i][2]) return false;
  }
  return true;
}

/* ---------------------------------------------------------------------- */

void FixRubbleHistory::restore_forces(int nlocal, double **f, double **torque) const
{
  for (int i = 0; i < nlocal; ++i) {
    const double *s = lastf + (bigint) i * NSAVE;
    f[i][0] += s[0];
    f[i][1] += s[1];
    f[i][2] += s[2];
    torque[i][0] += s[3];
    torque[i][1] += s[4];
    torque[i][2] += s[5];
  }
}

/* ---------------------------------------------------------------------- */

void FixRubbleHistory::copy_arrays(int i, int j, int /*delflag*/)
{
  const int n = npartner[i];
  npartner[j] = n;
  memcpy(partner + (bigint) j * maxpartner, partner + (bigint) i * maxpartner, n * sizeof(tagint));
  memcpy(hist + (bigint) j * maxpartner * nhist, hist + (bigint) i * maxpartner * nhist,
         (size_t) n * nhist * sizeof(double));
  memcpy(lastf + (bigint) j * NSAVE, lastf + (bigint) i * NSAVE, NSAVE * sizeof(double));
}

/* ---------------------------------------------------------------------- */

void FixRubbleHistory::set_arrays(int i)
{
  npartner[i] = 0;
  double *s = lastf + (bigint) i * NSAVE;
  for (int k = 0; k < NSAVE; ++k) s[k] = 0.0;
}

/* ---------------------------------------------------------------------- */

int FixRubbleHistory::pack_exchange(int i, double *buf)
{
  const int n = npartner[i];
  int m = 0;
  buf[m++] = n;
  const tagint *p = partner + (bigint) i * maxpartner;
  const double *h = hist + (bigint) i * maxpartner * nhist;
  for (int k = 0; k < n; ++k) {
    buf[m++] = ubuf(p[k]).d;
    for (int s = 0; s < nhist; ++s) buf[m++] = h[k * nhist + s];
  }
  const double *sv = lastf + (bigint) i * NSAVE;
  for (int k = 0; k < NSAVE; ++k) buf[m++] = sv[k];
  return m;
}

/* ---------------------------------------------------------------------- */

int FixRubbleHistory::unpack_exchange(int nlocal, double *buf)
{
  return unpack_entries(nlocal, buf, nhist);
}

/* ----------------------------------------------------------------------
   the contacts of one atom from a buffer with `stride` values per contact: those of this
   layout's first slots (a restart file with fewer slots leaves the others at zero)
------------------------------------------------------------------------- */

int FixRubbleHistory::unpack_entries(int nlocal, const double *buf, int stride)
{
  int m = 0;
  const int n = static_cast<int>(buf[m++]);
  if (n > maxpartner) grow_partners(n + 4);
  npartner[nlocal] = n;
  tagint *p = partner + (bigint) nlocal * maxpartner;
  double *h = hist + (bigint) nlocal * maxpartner * nhist;
  for (int k = 0; k < n; ++k) {
    p[k] = (tagint) ubuf(buf[m++]).i;
    for (int s = 0; s < nhist; ++s) h[k * nhist + s] = s < stride ? buf[m++] : 0.0;
  }
  double *sv = lastf + (bigint) nlocal * NSAVE;
  for (int k = 0; k < NSAVE; ++k) sv[k] = buf[m++];
  return m;
}

/* ---------------------------------------------------------------------- */

int FixRubbleHistory::pack_restart(int i, double *buf)
{
  // buf[0] is the total size, as the restart machinery requires
  const int m = pack_exchange(i, buf + 1) + 1;
  buf[0] = m;
  return m;
}

/* ---------------------------------------------------------------------- */

void FixRubbleHistory::unpack_restart(int nlocal, int nth)
{
  double **extra = atom->extra;
  int m = 0;
  for (int k = 0; k < nth; ++k) m += static_cast<int>(extra[nlocal][m]);
  m++;
  // nhist_file: the slots per contact of the file (fewer in files written before the contact
  // normal was stored), known from the global record, which is read first
  unpack_entries(nlocal, &extra[nlocal][m], nhist_file);
}

/* ---------------------------------------------------------------------- */

int FixRubbleHistory::size_restart(int i)
{
  return 2 + npartner[i] * (1 + nhist) + NSAVE;
}

/* ---------------------------------------------------------------------- */

int FixRubbleHistory::maxsize_restart()
{
  // local maximum; write_restart reduces it over processors itself
  int nmx = 0;
  for (int i = 0; i < atom->nlocal; ++i) nmx = MAX(nmx, npartner[i]);
  return 2 + nmx * (1 + nhist) + NSAVE;
}

/* ----------------------------------------------------------------------
   global state: the timestep of the saved forces
------------------------------------------------------------------------- */

void FixRubbleHistory::write_restart(FILE *fp)
{
  if (comm->me == 0) {
    // {entries, step of the saved forces, slots per contact}
    double list[3] = {3.0, (double) saved_step, (double) nhist};
    int size = 3 * sizeof(double);
    fwrite(&size, sizeof(int), 1, fp);
    fwrite(list, sizeof(double), 3, fp);
  }
}

/* ---------------------------------------------------------------------- */

void FixRubbleHistory::restart(char *buf)
{
  auto *list = reinterpret_cast<double *>(buf);
  saved_step = static_cast<bigint>(list[1]);
  // files written before the record held the slots per contact have the 7 slots of that time
  nhist_file = list[0] >= 3.0 ? static_cast<int>(list[2]) : RubbleContact::NHIST_NO_NORMAL;
  if (nhist_file < 1 || nhist_file > nhist)
    error->all(FLERR,
               "Fix {}: the restart file holds {} values per contact; this build reads at "
               "most {}",
               style, nhist_file, nhist);
}

/* ---------------------------------------------------------------------- */

double FixRubbleHistory::memory_usage()
{
  double bytes = (double) nmax * sizeof(int);
  bytes += (double) nmax * maxpartner * (sizeof(tagint) + nhist * sizeof(double));
  bytes += (double) nmax * NSAVE * sizeof(double);
  bytes += (double) lhist_max * (nhist * sizeof(double) + 2) + (double) loffset_max * sizeof(int);
  return bytes;
}
