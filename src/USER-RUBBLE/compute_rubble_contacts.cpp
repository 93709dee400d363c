/* ----------------------------------------------------------------------
   USER-RUBBLE: compute rubble/contacts (see docs/compute_rubble_contacts.md).

   compute ID group rubble/contacts [name ...]

   Local columns (one row per contact, each contact once): the columns named, in the order
   given, or all of them in the order of PairRubble::RECORD_NAMES (id1 id2 cx cy cz nx ny nz
   overlap fn fn_tot ftx fty ftz mrx mry mrz mtx mty mtz area sn slide roll twist fx fy fz; see
   pair_rubble.h and docs/compute_rubble_contacts.md).
   Per-atom vector: number of contacts of each atom in the group.
   Global scalar: elastic energy erased with the springs of contacts that ended (J, cumulative).
   Global vector (2): number of contacts listed, largest overlap among them (m; 0 without any).
------------------------------------------------------------------------- */

#include "compute_rubble_contacts.h"

#include "atom.h"
#include "error.h"
#include "force.h"
#include "memory.h"
#include "pair_rubble.h"
#include "update.h"

#include <cstring>
#include <string>

using namespace LAMMPS_NS;

/* ---------------------------------------------------------------------- */

ComputeRubbleContacts::ComputeRubbleContacts(LAMMPS *lmp, int narg, char **arg) :
    Compute(lmp, narg, arg), pair(nullptr), nmax_local(0), nmax_atom(0)
{
  for (int iarg = 3; iarg < narg; ++iarg) {
    int c = -1;
    for (int k = 0; k < PairRubble::NRECORD; ++k)
      if (strcmp(arg[iarg], PairRubble::RECORD_NAMES[k]) == 0) c = k;
    if (c < 0) {
      std::string names;
      for (const char *name : PairRubble::RECORD_NAMES) names += std::string(" ") + name;
      error->all(FLERR, "compute {}: unknown column {} (the columns are:{})", style, arg[iarg],
                 names);
    }
    for (int prev : columns)
      if (prev == c) error->all(FLERR, "compute {}: column {} given twice", style, arg[iarg]);
    columns.push_back(c);
  }
  if (columns.empty())
    for (int k = 0; k < PairRubble::NRECORD; ++k) columns.push_back(k);
  local_flag = 1;
  size_local_rows = 0;
  size_local_cols = static_cast<int>(columns.size());
  peratom_flag = 1;
  size_peratom_cols = 0;
  scalar_flag = 1;
  extscalar = 1;
  vector_flag = 1;
  size_vector = 2;
  extvector = -1;    // per element: the count is extensive, the largest overlap is not
  extlist = new int[2]{1, 0};
  vector = summary;
  timeflag = 1;    // pair rubble records contacts on the steps this compute is invoked on
  array_local = nullptr;
  vector_atom = nullptr;
}

/* ---------------------------------------------------------------------- */

ComputeRubbleContacts::~ComputeRubbleContacts()
{
  memory->destroy(array_local);
  memory->destroy(vector_atom);
  delete[] extlist;
}

/* ---------------------------------------------------------------------- */

void ComputeRubbleContacts::init()
{
  pair = dynamic_cast<PairRubble *>(force->pair_match("rubble", 1));
  if (!pair) error->all(FLERR, "compute {} requires pair_style rubble", style);
  pair->request_records(this);
}

/* ---------------------------------------------------------------------- */

// a contact is listed when either atom is in the group (the record's last two values are the
// atoms' group masks)
bool ComputeRubbleContacts::listed(const double *record) const
{
  const int ma = static_cast<int>(record[PairRubble::NRECORD]);
  const int mb = static_cast<int>(record[PairRubble::NRECORD + 1]);
  return (ma & groupbit) || (mb & groupbit);
}

/* ---------------------------------------------------------------------- */

void ComputeRubbleContacts::require_records()
{
  if (pair->records_step() != update->ntimestep)
    error->all(FLERR,
               "compute {}: pair rubble has no contact records for step {} (it records them "
               "on the steps that dumps and thermo output ask for; use this compute from "
               "dump local or thermo)",
               style, update->ntimestep);
}

/* ---------------------------------------------------------------------- */

void ComputeRubbleContacts::compute_local()
{
  invoked_local = update->ntimestep;
  require_records();
  const std::vector<double> &rec = pair->contact_records();
  const int nstore = PairRubble::NSTORE;
  const int ncol = static_cast<int>(columns.size());
  const int n = static_cast<int>(rec.size() / nstore);
  int count = 0;
  for (int k = 0; k < n; ++k)
    if (listed(&rec[k * nstore])) ++count;
  if (count > nmax_local) {
    nmax_local = MAX(count, 2 * nmax_local);
    memory->destroy(array_local);
    memory->create(array_local, nmax_local, ncol, "rubble/contacts:array_local");
  }
  int row = 0;
  for (int k = 0; k < n; ++k) {
    if (!listed(&rec[k * nstore])) continue;
    for (int c = 0; c < ncol; ++c) array_local[row][c] = rec[k * nstore + columns[c]];
    ++row;
  }
  size_local_rows = count;
}

/* ---------------------------------------------------------------------- */

void ComputeRubbleContacts::compute_peratom()
{
  invoked_peratom = update->ntimestep;
  if (atom->nmax > nmax_atom) {
    nmax_atom = atom->nmax;
    memory->destroy(vector_atom);
    memory->create(vector_atom, nmax_atom, "rubble/contacts:vector_atom");
  }
  pair->count_contacts(vector_atom);
  const int *mask = atom->mask;
  for (int i = 0; i < atom->nlocal; ++i)
    if (!(mask[i] & groupbit)) vector_atom[i] = 0.0;
}

/* ---------------------------------------------------------------------- */

double ComputeRubbleContacts::compute_scalar()
{
  invoked_scalar = update->ntimestep;
  scalar = pair->erased_energy();
  return scalar;
}

/* ----------------------------------------------------------------------
   the number of contacts listed and the largest overlap among them, over all ranks (each
   contact is recorded on one rank only), for thermo and variables without compute reduce
------------------------------------------------------------------------- */

void ComputeRubbleContacts::compute_vector()
{
  invoked_vector = update->ntimestep;
  require_records();
  const std::vector<double> &rec = pair->contact_records();
  const int nstore = PairRubble::NSTORE;
  const int n = static_cast<int>(rec.size() / nstore);
  double count = 0.0, ovmax = 0.0;
  for (int k = 0; k < n; ++k) {
    if (!listed(&rec[k * nstore])) continue;
    count += 1.0;
    ovmax = MAX(ovmax, rec[k * nstore + PairRubble::R_OVERLAP]);
  }
  MPI_Allreduce(&count, &summary[0], 1, MPI_DOUBLE, MPI_SUM, world);
  MPI_Allreduce(&ovmax, &summary[1], 1, MPI_DOUBLE, MPI_MAX, world);
}

/* ---------------------------------------------------------------------- */

double ComputeRubbleContacts::memory_usage()
{
  return (double) nmax_local * size_local_cols * sizeof(double) +
         (double) nmax_atom * sizeof(double);
}
