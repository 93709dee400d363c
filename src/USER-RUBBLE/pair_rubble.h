/* -*- c++ -*- ----------------------------------------------------------
   USER-RUBBLE: pair_style rubble, the contact model of rubble-pile SSDEM.

   Linear spring-dashpot normal force, stick-slip tangential friction, rolling and twisting
   spring-dashpot-sliders scaled by (beta R)^2, and cohesion c 4 (beta R)^2 acting only in
   contact (SPEC section 2; Zhang et al. 2017/2018, Jiang et al. 2015). The contact laws
   themselves live in rubble_contact.h; this class loops over neighbours, keeps the history in
   FixRubbleHistory, tallies energy and virial, and watches overlaps and the time step.
------------------------------------------------------------------------- */

#ifndef LMP_PAIR_RUBBLE_H
#define LMP_PAIR_RUBBLE_H

#include "pair.h"

#include "rubble_contact.h"

#include <vector>

namespace LAMMPS_NS {

class PairRubble : public Pair {
 public:
  PairRubble(class LAMMPS *);
  ~PairRubble() override;

  void compute(int, int) override;
  void settings(int, char **) override;
  void coeff(int, char **) override;
  void init_style() override;
  double init_one(int, int) override;
  void write_restart(FILE *) override;
  void read_restart(FILE *) override;
  void write_restart_settings(FILE *) override;
  void read_restart_settings(FILE *) override;
  void *extract(const char *, int &) override;
  double memory_usage() override;

  // ---- per-contact records for compute rubble/contacts
  // 28 output columns, then the group masks of the two atoms (for group filtering)
  static constexpr int NRECORD = 28;
  static constexpr int NSTORE = NRECORD + 2;
  // A compute registers itself at init; records are made on the steps it will be invoked on.
  void request_records(class Compute *c) { contacts_computes.push_back(c); }
  const std::vector<double> &contact_records() const { return records; }
  bigint records_step() const { return records_at; }

  // Elastic energy left in the sliding, rolling and twisting springs of contacts that ended
  // (the model erases history at separation), summed over all processors since the pair began.
  double erased_energy();

  // Coefficients of a type pair (after init_one has mixed them), for fixes reusing the laws.
  const RubbleContact::Params &type_params(int i, int j) const { return params[i][j]; }

 protected:
  RubbleContact::Params **params;
  double *maxrad;     // per type, largest radius present
  double *minmass;    // per type, smallest mass present
  double tau_min;     // collision time of the stiffest, lightest contact
  double tau_kn;      // k_N of that contact

  // run-time checks (pair_style keywords)
  double overlap_warn;     // fraction of the smaller radius that triggers a warning
  double overlap_stop;     // fraction that stops the run
  double dt_warn_steps;    // warn when tau/dt falls below this
  double dt_stop_steps;    // stop when tau/dt falls below this
  int check_every;         // steps between the collective overlap/NaN checks
  int overlap_warned;

  class FixRubbleHistory *fix_history;
  std::vector<class Compute *> contacts_computes;
  std::vector<double> records;
  bigint records_at;
  double erased_local;

  // Working copy of the history aligned with the neighbour list (one entry per neighbour pair,
  // streamed through in the force loop). The per-atom store in FixRubbleHistory is the
  // persistent copy: it is filled from here before atoms migrate (pre_exchange), at the end
  // of a run and before restart files, and read back after each neighbour-list rebuild.
  double *lhist;
  unsigned char *ltouch;
  int *loffset;
  bigint list_built;    // neighbor->lastcall the working copy belongs to, -1 if none
  int lhist_max, loffset_max;
  void working_from_store();

  // Contacts are evaluated in batches of touching pairs (see contact_loop): a gather pass
  // copies what the laws read into the columns of a ContactBatch, the laws run over the batch
  // with one SIMD lane per contact, and a scatter pass adds forces and torques and stores the
  // history back.
  struct ContactBatch;
  ContactBatch *batch;
  ContactBatch *rare_batch;          // contacts the fast kernel flagged, for the exact kernel
  RubbleContact::Coeffs *coeffs;     // per type pair, [itype * (ntypes + 1) + jtype]
  bool coeffs_ready;                 // set up for this run
  bool coeffs_uniform;               // all type pairs alike: the batch columns are filled once
  bool any_rolling, any_cohesive;    // which kernel the scene needs
  void prepare_coeffs();
  template <int ROLLING, int COHESIVE, int MODE, int EXACT>
  double evaluate_batch(ContactBatch *b, int nb, double dt);
  using BatchKernel = double (PairRubble::*)(ContactBatch *, int, double);
  BatchKernel select_kernel(int mode, bool exact) const;

 public:
  void store_from_working();
  void count_contacts(double *per_atom);

  void allocate();
  void set_params(int, int, const RubbleContact::Params &);
  void check_run_state(double maxratio, double kn_at_max, int nonfinite);
  template <int EVFLAG, int RECORD>
  void contact_loop(bool advance, bool apply, double &maxratio, double &kn_needed, int &nonfinite);
};

}    // namespace LAMMPS_NS

#endif
