/* -*- c++ -*- ----------------------------------------------------------
   USER-RUBBLE: pair_style rubble, the contact model of rubble-pile SSDEM.

   Linear spring-dashpot normal force, stick-slip tangential friction, rolling and twisting
   spring-dashpot-sliders scaled by (beta R)^2, and cohesion c 4 (beta R)^2 acting only in
   contact (docs/model.md eqs. 1-11; Zhang et al. 2018, ApJ 857, 15, Sect. 2; rolling and
   twisting after Jiang et al. 2015). The contact laws themselves live in rubble_contact.h
   (plain) and rubble_contact_batch.h (lane-wise). This class keeps settings and coefficients,
   loops over neighbours, keeps the history in FixRubbleHistory, tallies energy and virial, and
   watches overlaps and the time step. Two contact loops compute the same forces: the plain one
   here in pair_rubble.cpp (`kernel scalar`), and the batched one of pair_rubble_batch.cpp
   (`kernel batch`, the default, about twice as fast).
------------------------------------------------------------------------- */

#ifndef LMP_PAIR_RUBBLE_H
#define LMP_PAIR_RUBBLE_H

#include "pair.h"

#include "rubble_contact.h"

#include <vector>

namespace RubbleContact {
namespace Lanes {
struct Coeffs;
}
}    // namespace RubbleContact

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
  // The columns of a record, in order; RECORD_NAMES holds their names, which are the keywords
  // of compute rubble/contacts and the column names the python readers use. A record is these
  // NRECORD columns, then the group masks of the two atoms (for group filtering).
  // clang-format off
  enum RecordColumn {
    R_ID1, R_ID2,                // atom ids, id1 < id2
    R_CX, R_CY, R_CZ,            // contact point (on the radical plane)
    R_NX, R_NY, R_NZ,            // unit normal from id1 to id2
    R_OVERLAP,                   // delta
    R_FN, R_FN_TOT,              // normal force (compressive positive) without, with cohesion
    R_FTX, R_FTY, R_FTZ,         // sliding force on id1
    R_MRX, R_MRY, R_MRZ,         // rolling moment on id1
    R_MTX, R_MTY, R_MTZ,         // twisting moment on id1
    R_AREA, R_SN,                // A_eff and S_N = fn_tot / A_eff
    R_SLIDE, R_ROLL, R_TWIST,    // 1 if that cap is active
    R_FX, R_FY, R_FZ,            // total contact force on id1
    NRECORD
  };
  static constexpr const char *RECORD_NAMES[NRECORD] = {
      "id1", "id2",
      "cx", "cy", "cz",
      "nx", "ny", "nz",
      "overlap",
      "fn", "fn_tot",
      "ftx", "fty", "ftz",
      "mrx", "mry", "mrz",
      "mtx", "mty", "mtz",
      "area", "sn",
      "slide", "roll", "twist",
      "fx", "fy", "fz"};
  // clang-format on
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
  bool use_batch;    // kernel batch (default) or kernel scalar
  // the law variants (pair_style roll_lever and slip), copied into every type pair's Params
  RubbleContact::RollLever roll_lever;    // rolling velocity with the lever-arm term (default)
  RubbleContact::SlipRule slip;           // a sliding contact clears its spring (default)

  class FixRubbleHistory *fix_history;
  std::vector<class Compute *> contacts_computes;
  std::vector<double> records;
  bigint records_at;
  double erased_local;

  // ---- what both contact loops do per contact besides the laws. The plain loop
  // (pair_rubble.cpp) and the batched one (pair_rubble_batch.cpp) find, orient, evaluate and
  // apply contacts each in their own way; everything else a contact needs is here, once, so
  // that the two cannot drift apart: its history when it begins or ends (touch_changed), who
  // counts a contact that straddles two processors (counted_here), the overlap check
  // (RunChecks::note_overlap, with the k_N rule of eq. 10), and the energy/virial tally and
  // the output record (contact_done). The definitions are inline, below the class.

  // What the contact loops report to the collective checks of check_run_state.
  struct RunChecks {
    double maxratio = 0.0;     // largest overlap / smaller radius
    double kn_needed = 0.0;    // k_N that would bring that overlap to KN_OVERLAP (1%)
    int nonfinite = 0;         // a force or torque was not finite
    void note_overlap(double delta, double rmin, double kn);
    void note_sum(double sum_of_forces_and_torques);
  };

  // One contact as compute rubble/contacts records it, in the orientation a -> b.
  struct ContactOutput {
    int a, b;                          // local indices of the atoms (a has the smaller id)
    RubbleContact::Vec3 n;             // unit normal from a to b
    double la, delta, fn, fn_total;    // lever arm of a, overlap, normal forces
    RubbleContact::Vec3 ft, mr, mt;    // sliding force, rolling and twisting moments on a
    double area;                       // A_eff
    int flags;                         // RubbleContact::CapFlag bits
    RubbleContact::Vec3 f;             // total contact force on a
  };
  void add_record(const ContactOutput &o);

  // One evaluated contact as the loops hand it to contact_done, in the orientation (i, j) of
  // the neighbour list.
  struct ContactDone {
    int i, j;                  // local indices
    bool counted;              // counted_here(i, j)
    double delta, rmin, kn;    // overlap, smaller radius, k_N of the type pair
    double energy;             // pair energy of the contact (only read when eflag is set)
    double fx, fy, fz;         // force on i
    double dx, dy, dz;         // x_i - x_j
  };

  // A contact between two processors is evaluated on both; its erased energy and its output
  // record are counted once, on the processor of its smaller id (both atoms are local, or i
  // has the smaller id).
  static bool counted_here(int j, int nlocal, bool i_first) { return j < nlocal || i_first; }
  static bool counted_here(int j, int nlocal, tagint itag, tagint jtag)
  {
    return counted_here(j, nlocal, itag < jtag);
  }
  // A neighbour pair began or ceased to touch (the caller tests `touching != touched`): a new
  // contact starts from zero springs; an ended one has its history erased (the model forgets
  // it), and the elastic energy its springs still held is added to `erased` if it is counted
  // here.
  static void touch_changed(bool touching, unsigned char &touched, double *h, bool counted,
                            const RubbleContact::Params &p, double ri, double rj, double &erased);
  // After the laws: the overlap check, one ev_tally_xyz with the pair force (if `tally`), and
  // the record of compute rubble/contacts (if `record` and the contact is counted here), which
  // `output()` makes only then.
  template <class Output>
  void contact_done(const ContactDone &c, bool tally, bool record, int nlocal, RunChecks &rc,
                    const Output &output);
  // An atom touching its own periodic image: stop, naming it.
  [[noreturn]] void touches_own_image(tagint tag);

  // The plain contact loop (pair_rubble.cpp): one contact at a time with the laws of
  // rubble_contact.h.
  void compute_scalar(bool record, bool advance, bool apply, RunChecks &rc);

  // The batched contact loop (pair_rubble_batch.cpp). Contacts are evaluated in batches of
  // touching pairs: a gather pass copies what the laws read into the columns of a
  // ContactBatch, the lane-wise laws run over the batch with one SIMD lane per contact, and a
  // scatter pass adds forces and torques and stores the history back.
  void compute_batched(bool record, bool advance, bool apply, RunChecks &rc);
  struct ContactBatch;
  ContactBatch *batch;
  ContactBatch *rare_batch;                // contacts the fast kernel flagged, for the exact one
  RubbleContact::Lanes::Coeffs *coeffs;    // per type pair, [itype * (ntypes + 1) + jtype]
  bool coeffs_ready;                       // set up for this run
  bool coeffs_uniform;               // all type pairs alike: the batch columns are filled once
  bool any_rolling, any_cohesive;    // which kernel the scene needs
  void prepare_coeffs();
  void destroy_batches();
  // The loop and its kernels are compiled for an instruction set ISA: 0 the plugin's own
  // (pair_rubble_batch.cpp), 1 x86-64-v4 (pair_rubble_batch_avx512.cpp, the same source compiled
  // again with AVX-512), which compute_batched chooses at run time where the CPU has it.
  template <int ISA, int ROLLING, int COHESIVE, int MODE, int EXACT>
  double evaluate_batch(ContactBatch *b, int nb, double dt);
  using BatchKernel = double (PairRubble::*)(ContactBatch *, int, double);
  template <int ISA> BatchKernel select_kernel(int mode, bool exact) const;
  template <int ISA, int EVFLAG, int RECORD>
  void batch_loop(bool advance, bool apply, RunChecks &rc);
  template <int ISA> void compute_batched_isa(bool record, bool advance, bool apply, RunChecks &rc);

 public:
  // number of contacts of each local atom
  void count_contacts(double *per_atom);

  void allocate();
  void set_params(int, int, const RubbleContact::Params &);
  void check_cohesion(int, int, const RubbleContact::Params &, double, double, bool);
  void check_run_state(const RunChecks &rc);
};

/* ----------------------------------------------------------------------
   the per-contact helpers shared by the two contact loops (see the class)
------------------------------------------------------------------------- */

// The largest overlap relative to the smaller radius, and the k_N that would bring it to
// KN_OVERLAP of that radius (docs/model.md eq. 10), for the messages of check_run_state.
inline void PairRubble::RunChecks::note_overlap(double delta, double rmin, double kn)
{
  if (delta > maxratio * rmin) {
    maxratio = delta / rmin;
    kn_needed = RubbleContact::kn_for_overlap(kn, maxratio);
  }
}

// The loops sum every force and torque they compute: a single non-finite one makes it so.
inline void PairRubble::RunChecks::note_sum(double sum)
{
  if (!std::isfinite(sum)) nonfinite = 1;
}

inline void PairRubble::touch_changed(bool touching, unsigned char &touched, double *h,
                                      bool counted, const RubbleContact::Params &p, double ri,
                                      double rj, double &erased)
{
  if (touching) {
    touched = 1;
    for (int s = 0; s < RubbleContact::NHIST; ++s) h[s] = 0.0;
  } else {
    touched = 0;
    if (counted) erased += RubbleContact::spring_energy(p, ri, rj, h);
  }
}

template <class Output>
RUBBLE_INLINE void PairRubble::contact_done(const ContactDone &c, bool tally, bool record,
                                            int nlocal, RunChecks &rc, const Output &output)
{
  rc.note_overlap(c.delta, c.rmin, c.kn);
  if (tally) ev_tally_xyz(c.i, c.j, nlocal, 0, c.energy, 0.0, c.fx, c.fy, c.fz, c.dx, c.dy, c.dz);
  if (record && c.counted) add_record(output());
}

}    // namespace LAMMPS_NS

#endif
