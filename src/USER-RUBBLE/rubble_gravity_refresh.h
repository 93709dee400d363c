/* -*- c++ -*- ----------------------------------------------------------
   USER-RUBBLE gravity library: the refresh of the field and its reuse in between.

   No LAMMPS and no MPI in here. A Refresh holds the tree of the last evaluation and, when asked
   to keep it, the field of every particle with the positions and masses it was computed at.
   Between refreshes the stored field serves again:
   - frozen(): as it is (fix gravity/tree keyword every k);
   - reuse(): carried along with the best-fitting rigid motion of the particles, the few that
     moved off that motion ("movers") summed afresh by a walk of the stored tree and corrected
     as sources for everybody, the net force and torque taken out (keyword tol;
     docs/fix_gravity_tree.md, "Error-controlled refresh", on the field of docs/model.md
     eq. (12) and its expansion eq. (13)). It says when the field must be recomputed instead.
   The particles may be spread over several processes: every call is made by all of them, each
   with its own particles, and the sums they need are added up through a Reduce (the fix's
   MPI_Allreduce; SerialReduce for one process). Every decision is taken on reduced values, so
   all processes take the same one, and sums over movers run in stored order, so the result
   does not depend on the number of processes (to round-off).
------------------------------------------------------------------------- */

#ifndef RUBBLE_GRAVITY_REFRESH_H
#define RUBBLE_GRAVITY_REFRESH_H

#include "rubble_gravity_tree.h"

#include <vector>

namespace rubble::gravity {

// Sums, maxima and concatenations over all processes, in place, on every process.
class Reduce {
 public:
  virtual ~Reduce() = default;
  virtual void sum(double *v, int n) = 0;
  virtual void sum(int *v, int n) = 0;
  virtual void max(double *v, int n) = 0;
  // every process's values, concatenated in process order
  virtual void gather(const std::vector<double> &mine, std::vector<double> &all) = 0;
  virtual void gather(const std::vector<int> &mine, std::vector<int> &all) = 0;
};

// one process: the sums are the values
class SerialReduce final : public Reduce {
 public:
  void sum(double *, int) override {}
  void sum(int *, int) override {}
  void max(double *, int) override {}
  void gather(const std::vector<double> &mine, std::vector<double> &all) override { all = mine; }
  void gather(const std::vector<int> &mine, std::vector<int> &all) override { all = mine; }
};

// The rotation R (row-major) that best maps offsets p onto offsets q, minimising
// sum m |R p - q|^2, from H = sum m p q^T (row-major): Horn's quaternion method (Horn 1987,
// J. Opt. Soc. Am. A 4:629). R is a proper rotation even for a body on a line or a plane.
void best_rotation(const double H[9], double R[9]);

struct RefreshSettings {
  double tol = 0.0;         // largest estimated relative error of a reused field (reuse())
  int every_max = 1000;     // reuse at most this many steps after the refresh
  double movers = 0.005;    // largest fraction of the particles summed alone before a refresh
  bool momentum = true;     // take out the net force and torque (modes tree and fmm)
  // leave out a mover's correction of a particle's field where it is bounded below
  // cut x tol x G M / L^2 / (number of movers), M the group's mass and L its size (0: every
  // pair, the exact corrections): at most cut x tol x G M / L^2 in all on any particle
  double cut = 0.0;
};

// What one reuse() did. When ok is false the field must be recomputed (on every process).
struct Reuse {
  bool ok = false;
  int movers = 0;           // particles summed afresh, all processes
  double estimate = 0.0;    // largest estimated relative error of a reused field, all processes
  double denergy = 0.0;     // U - U(refresh) over this process's particles (sum over processes)
};

// The rigid motion of the last reuse(): a particle at x0 at the refresh belongs at
// X + R (x0 - X0) now (X0, X: centres of mass of the fitted particles then and now).
struct RigidFit {
  double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  double X[3] = {0, 0, 0}, X0[3] = {0, 0, 0};
};

class Refresh {
 public:
  explicit Refresh(const Settings &s = Settings(), const RefreshSettings &r = RefreshSettings());

  // the tree's settings (Tree::set_settings) and the reuse's
  void set_settings(const Settings &s) { tree_.set_settings(s); }
  const Settings &settings() const { return tree_.settings(); }
  void set_refresh(const RefreshSettings &r) { rset = r; }
  const RefreshSettings &refresh_settings() const { return rset; }

  // A refresh: the tree of all n particles (positions x, 3 per particle, and masses m, the same
  // on every process), the field on the targets (Tree::evaluate; target[i] != 0, this
  // process's particles), the net force and torque taken out (momentum, modes tree and fmm).
  // With keep, the field of all particles is gathered from the processes and kept with x and m
  // for frozen() and reuse(); otherwise any kept field is dropped.
  Interactions refresh(int n, const double *x, const double *m, const char *target, double *acc,
                       double *phi, bool keep, Reduce &comm);
  // The same field from a tree of its own: the kept field and tree stay (diagnostics).
  Interactions evaluate(int n, const double *x, const double *m, const char *target, double *acc,
                        double *phi, Reduce &comm) const;
  // The field applied on the targets (acc in the order of x; fix gravity/tree keyword check)
  // against a fresh one there (evaluate()): rms = RMS of the difference over the RMS field,
  // max = largest difference over the RMS field, both over all processes.
  void check(int n, const double *x, const double *m, const char *target, const double *acc,
             double &rms, double &max, Reduce &comm) const;

  // Between refreshes, this process's n particles: idx[k] the stored index of particle k (its
  // position in the arrays of the refresh; -1 if unknown), x its position now, m its mass.
  // Write acc (3 n) and phi (n). Both return false on every process when a particle is unknown
  // or the count changed.
  // frozen(): the stored field as it is; denergy = -sum m a(x0).(x - x0), the energy of the
  // frozen field to first order.
  bool frozen(int n, const int *idx, const double *x, const double *m, double *acc, double *phi,
              double &denergy, Reduce &comm) const;
  // reuse(): the error-controlled reuse, `steps` after the refresh (docs/fix_gravity_tree.md).
  Reuse reuse(int n, const int *idx, const double *x, const double *m, long long steps, double *acc,
              double *phi, Reduce &comm);

  // the kept field in stored order (restart files): acc 3, phi 1, position 3, mass 1 per
  // particle
  bool kept() const { return keep_; }
  int nkept() const { return static_cast<int>(fphi.size()); }
  const std::vector<double> &kept_acc() const { return facc; }
  const std::vector<double> &kept_phi() const { return fphi; }
  const std::vector<double> &kept_x() const { return fx0; }
  const std::vector<double> &kept_m() const { return fm; }
  // take a kept field back (from a restart file); without masses (m == nullptr) only frozen()
  // can use it. The tree is rebuilt from x and m when reuse() first needs it.
  void restore(int n, const double *acc, const double *phi, const double *x, const double *m);
  void forget() { keep_ = false; }

  const Tree &tree() const { return tree_; }
  const RigidFit &fit() const { return fit_; }
  double memory_usage() const;

 private:
  Tree tree_;    // the tree of the last refresh (or restore)
  RefreshSettings rset;
  bool keep_ = false;        // facc, fphi, fx0 (and fm) hold the field of the refresh
  bool tree_kept = false;    // tree_ was built from fx0, fm
  std::vector<double> facc, fphi, fx0, fm;    // stored order
  double ref_com[3] = {0, 0, 0};              // centre of mass at the refresh
  double ref_size = 0.0;                      // L = sqrt(5/3) x the mass-weighted RMS radius there
  double ref_mass = 0.0;                      // M, the stored particles' mass
  std::vector<char> fit_out;                  // stored order: left out of the rigid fit (movers)
  bool fit_ref_valid = false;                 // fit_mass, fit_com hold the fitted particles' values
  double fit_mass = 0.0, fit_com[3] = {0, 0, 0};
  RigidFit fit_;
  std::vector<double> ybuf;       // positions mapped back to the refresh's frame
  std::vector<char> mover_buf;    // movers of this step

  bool balanced() const { return rset.momentum && settings().mode != Mode::direct; }
  void balance(int n, const double *x, const double *m, double *acc, const char *target,
               Reduce &comm) const;
  void set_reference();
  void fit_reference();
  void keep_field(int n, const double *x, const double *m, const char *target, const double *acc,
                  const double *phi, Reduce &comm);
  Reuse reuse_quiet(int n, const int *idx, const double *quiet, double corr, double emax,
                    double *acc, double *phi, Reduce &comm) const;
  Reuse reuse_movers(int n, const int *idx, const double *m, int nmov, double emax, double *acc,
                     double *phi, Reduce &comm);
};

}    // namespace rubble::gravity

#endif
