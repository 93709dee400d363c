/* -*- c++ -*- ----------------------------------------------------------
   USER-RUBBLE: compute rubble/contacts -- per-contact data of pair rubble (local array, for
   dump local), the number of contacts of each atom (per-atom vector), the erased spring energy
   (global scalar) and the number of contacts and largest overlap (global vector).
------------------------------------------------------------------------- */

#ifndef LMP_COMPUTE_RUBBLE_CONTACTS_H
#define LMP_COMPUTE_RUBBLE_CONTACTS_H

#include "compute.h"

#include <vector>

namespace LAMMPS_NS {

class ComputeRubbleContacts : public Compute {
 public:
  ComputeRubbleContacts(class LAMMPS *, int, char **);
  ~ComputeRubbleContacts() override;
  void init() override;
  void compute_local() override;
  void compute_peratom() override;
  double compute_scalar() override;
  void compute_vector() override;
  double memory_usage() override;

 private:
  class PairRubble *pair;
  std::vector<int> columns;    // the record column (PairRubble::RecordColumn) of each output column
  int nmax_local, nmax_atom;
  double summary[2];    // the global vector: contacts listed, largest overlap (m)
  void require_records();
  bool listed(const double *record) const;
};

}    // namespace LAMMPS_NS

#endif
