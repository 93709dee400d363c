/* -*- c++ -*- ----------------------------------------------------------
   USER-RUBBLE: contact-history store of pair_style rubble.

   Created by pair rubble itself (ID RUBBLE_HISTORY); not meant to be issued by users. The fix
   owns all of the contact history and both directions of its synchronisation; it knows nothing
   of the pair style (the FixNeighHistory shape):

   - the working copy, aligned with the pair's neighbour list (one entry per neighbour pair,
     streamed through by the force loop): history(ii, jj) is that of neighbour jj of the ii-th
     atom of the list, touched(ii, jj) whether the pair touched at the last force call. It is
     filled from the per-atom store after each neighbour-list rebuild (sync_working, called by
     the pair at each force call with its list);
   - the per-atom store, the persistent copy: filled from the working copy before atoms migrate
     or are sorted (pre_exchange), at the end of a run (post_run) and, by the pair, before
     restart files are written (store_from_working).

   Every atom carries, for each partner it touches, the partner's global id and the contact's
   springs (RubbleContact::NHIST doubles, in the orientation of the smaller id). Both atoms of a
   contact keep the same copy, so the history travels with the atoms between processors (pack/
   unpack_exchange), follows atom sorting (copy_arrays) and is written to restart files, without
   any reverse communication: with newton_pair off each processor that sees a contact updates the
   copies of its own atoms, identically, since the contact is always evaluated from the smaller id.

   The store also keeps each atom's last pair force and torque with the position they were
   computed at, so that the setup of a continued or restarted run reproduces the force of the
   step before it instead of recomputing it from full-step velocities (bit-exact continuation).
------------------------------------------------------------------------- */

#ifndef LMP_FIX_RUBBLE_HISTORY_H
#define LMP_FIX_RUBBLE_HISTORY_H

#include "fix.h"

#include "rubble_contact.h"

namespace LAMMPS_NS {

class FixRubbleHistory : public Fix {
 public:
  FixRubbleHistory(class LAMMPS *, int, char **);
  ~FixRubbleHistory() override;
  int setmask() override;
  void setup_pre_exchange() override;
  void pre_exchange() override;
  void post_run() override;

  void grow_arrays(int) override;
  void copy_arrays(int, int, int) override;
  void set_arrays(int) override;
  int pack_exchange(int, double *) override;
  int unpack_exchange(int, double *) override;
  int pack_restart(int, double *) override;
  void unpack_restart(int, int) override;
  int size_restart(int) override;
  int maxsize_restart() override;
  void write_restart(FILE *) override;
  void restart(char *) override;
  double memory_usage() override;

  // ---- the working copy, aligned with the neighbour list of the last sync_working
  // Bring the working copy in line with `list`: after a rebuild of the list (or an
  // invalidate_working) it is refilled from the per-atom store.
  void sync_working(class NeighList *list);
  // Forget the working copy (at the init of a run): the next sync_working refills it.
  void invalidate_working() { list_built = -1; }
  // Per-atom store <- working copy (both atoms of a contact, if local).
  void store_from_working();
  // Contacts of each local atom, from the working copy.
  void count_contacts(double *per_atom) const;
  // History of neighbour jj of the ii-th atom of the list (NHIST doubles), and its touch flag.
  double *history(int ii, int jj) const
  {
    return lhist + (bigint) (loffset[ii] + jj) * RubbleContact::NHIST;
  }
  unsigned char &touched(int ii, int jj) const { return ltouch[loffset[ii] + jj]; }
  // The same as flat arrays, for the force loops: entry e = working_offset()[ii] + jj.
  double *working_history() const { return lhist; }
  unsigned char *working_touch() const { return ltouch; }
  // [entry]: ORIENT_FIRST if atom i of the entry has the smaller id, ORIENT_SELF if atom j is an
  // image of atom i (ids do not change between rebuilds: set once per rebuild, so that the force
  // loops need not read both ids of each contact)
  static constexpr unsigned char ORIENT_FIRST = 1, ORIENT_SELF = 2;
  const unsigned char *working_orient() const { return lorient; }
  const int *working_offset() const { return loffset; }

  // ---- the per-atom store
  // History of atom i's contact with partner tag `t`, or nullptr.
  double *find(int i, tagint t)
  {
    const int n = npartner[i];
    const tagint *p = partner + (bigint) i * maxpartner;
    for (int k = 0; k < n; ++k)
      if (p[k] == t) return hist + ((bigint) i * maxpartner + k) * nhist;
    return nullptr;
  }
  // Find or create (zeroed) the entry of atom i for partner t.
  double *find_or_add(int i, tagint t);
  void save_forces(int nlocal, double **f, double **torque, double **x, bigint step);
  bool saved_forces_match(int nlocal, double **x, bigint step) const;
  void restore_forces(int nlocal, double **f, double **torque) const;

  int *npartner;      // contacts per atom
  tagint *partner;    // [atom * maxpartner + k]: partner global id
  double *hist;       // [(atom * maxpartner + k) * nhist + slot]
  double *lastf;      // [atom * NSAVE]: pair force (3), torque (3), position (3)
  int maxpartner;     // capacity per atom (grows on demand)
  int nhist;
  bigint saved_step;    // timestep of the saved forces, -1 if none
  int nhist_file;       // values per contact in the restart file being read

 private:
  static constexpr int NSAVE = 9;
  int nmax;

  class NeighList *list;     // the list the working copy is aligned with
  double *lhist;             // [entry * NHIST + slot]
  unsigned char *ltouch;     // [entry]: 1 if the pair touched at the last force call
  unsigned char *lorient;    // [entry]: ORIENT_FIRST | ORIENT_SELF bits
  int *loffset;              // [ii]: first entry of the ii-th atom of the list
  bigint list_built;         // neighbor->lastcall the working copy belongs to, -1 if none
  int lhist_max, loffset_max;
  void working_from_store();
  void grow_partners(int newmax);
  int unpack_entries(int nlocal, const double *buf, int stride);
  void update_maxexchange();
};

}    // namespace LAMMPS_NS

#endif
