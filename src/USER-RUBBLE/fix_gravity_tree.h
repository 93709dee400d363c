/* -*- c++ -*- ----------------------------------------------------------
   USER-RUBBLE: fix gravity/tree

   Newtonian self-gravity of the particles of a group in an open (non-periodic) box, with a
   Barnes-Hut octree (monopole, quadrupole or octupole cells about their centre of mass), with
   cell-cell interactions and local Taylor expansions on the same tree (mode fmm), or by direct
   summation. Every MPI rank all-gathers positions and masses of the group, builds the same global
   tree from particles ordered by atom ID, and evaluates the field on its own atoms, so the result
   does not depend on the number of ranks (to round-off with the momentum correction, whose net
   force and torque are summed over ranks; bit for bit without). The fix parses, gathers,
   tallies energy and virial, reuses the field between refreshes and keeps it in restarts; the
   tree, the walks, the kernels and the expansions are the library of rubble_gravity_tree.h (no
   LAMMPS in it). The field is docs/model.md eq. (12), its expansion eq. (13). See
   docs/fix_gravity_tree.md.
------------------------------------------------------------------------- */

#ifndef RUBBLE_FIX_GRAVITY_TREE_H
#define RUBBLE_FIX_GRAVITY_TREE_H

#include "fix.h"

#include "rubble_gravity_tree.h"

#include <vector>

namespace LAMMPS_NS {

class FixGravityTree : public Fix {
 public:
  FixGravityTree(class LAMMPS *, int, char **);
  ~FixGravityTree() override;
  int setmask() override;
  void init() override;
  void setup(int) override;
  void post_force(int) override;
  double compute_scalar() override;
  double compute_vector(int) override;
  void write_restart(FILE *) override;
  void restart(char *) override;
  double memory_usage() override;

 private:
  rubble::gravity::Settings gset;    // G, theta, order, mode, softening, simd, leaf, ngroup
  rubble::gravity::Tree tree;        // the library: tree, walks, kernels, expansions
  int refresh_every;                 // recompute the field every k steps, reuse it in between
  // Error-controlled refresh (keyword tol): between evaluations the stored field is carried
  // along with the best-fitting rigid motion of the group, particles that moved off that motion
  // by more than tol of the body's size are evaluated afresh (and corrected as sources), and
  // the field is recomputed when they become too many or every_max steps have passed.
  double refresh_tol;    // 0: off (fixed interval refresh_every)
  int every_max;         // safety cap on the interval with tol
  double movers_max;     // fraction of the group that may be re-evaluated before a refresh
  int check_every;       // diagnostic: every n steps compare the applied field with a fresh one
  double soft;           // Plummer softening length; < 0 means "automatic" (init())
  bool momentum;         // remove the net force and torque of the tree's field (keyword momentum)

  // ---- gathered group, ordered by atom ID (identical on every rank) ----
  int ntotal;                         // particles in the group
  std::vector<double> stag;           // atom IDs, ascending ("sorted order")
  std::vector<int> sidx;              // stored index of each atom of `mine` (stored_indices)
  std::vector<int> gsrc;              // sorted order -> position in the all-gathered buffer
  std::vector<double> gx, gm;         // positions (3 per particle) and masses, sorted order
  std::vector<int> mine;              // local indices of my group atoms (gather order)
  std::vector<int> counts, displs;    // all-gather layout (particles per rank)
  std::vector<char> target;           // sorted order -> 1 if the atom is mine
  std::vector<double> sacc, sphi;     // the library's field, sorted order (mine only are set)

  // ---- stored field for reuse between refreshes (only when refresh_every > 1) ----
  bool field_valid;
  bigint last_refresh;                    // step of the last evaluation
  std::vector<double> facc, fphi, fx0;    // acceleration (3), potential, position (3), sorted order
  std::vector<double> fm;                 // masses at the refresh, sorted order (mode tol)
  double ref_com[3];                      // centre of mass at the refresh
  double ref_size;                        // sqrt(5/3) x mass-weighted RMS radius at the refresh
  bool tree_valid;                        // the library holds the tree of the refresh
  std::vector<char> fit_out;              // sorted order: left out of the rigid fit (movers)
  bool fit_ref_valid;                     // fit_mass, fit_com hold the fitted particles' values
  double fit_mass, fit_com[3];            // mass and centre at the refresh of the fitted ones
  std::vector<double> ybuf;               // reuse scratch: positions mapped back (mine order)
  std::vector<char> mover_buf;            // reuse scratch: movers of this step (mine order)
  double rot[9];                          // rigid turn of the group since the refresh (row-major)
  double err_est;                         // largest error estimate of a reused field this step
  double nmovers;                         // particles evaluated afresh this step
  double check_rms, check_max;            // last `check`: applied against fresh field
  bigint steps_since;                     // steps since the last refresh (output)

  // ---- per-step results ----
  std::vector<double> acc;     // acceleration of my group atoms (3 per atom, mine order)
  std::vector<double> phi;     // potential of my group atoms
  double com_all[3];           // centre of mass of the group at the last evaluation
  double energy;               // group potential energy (global) at the last evaluation
  double energy_corr_local;    // first-order energy change since then, my atoms
  bigint energy_corr_step;     // step for which energy_corr_local was computed
  bigint energy_step;          // step for which energy_now holds a reduced value
  double energy_now;
  double time_last, time_total;    // wall time of the last evaluation, cumulative
  double time_force;               // wall time of this rank in post_force (every step), cumulative
  double nevals;
  double inter_pp, inter_pc;    // mean particle-particle / particle-cell interactions
  double inter_cc;              // cell-cell interactions (M2L) per particle
  double cpu_last;              // processor time of the last evaluation (s)
  double treedepth_out, ncells_out;

  void evaluate();
  void gather();
  void find_mine();
  void store_field();
  bool reuse_field();
  bool reuse_tolerant();
  int stored_indices();
  void set_reference();
  void fit_reference();
  void check_field();
  void balance(const double *x, const double *m, double *a, const char *tg);
  double current_energy();
  void check_box() const;
  void check_mass();
};

}    // namespace LAMMPS_NS

#endif
