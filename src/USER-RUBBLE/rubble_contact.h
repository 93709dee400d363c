/* -*- c++ -*- ----------------------------------------------------------
   USER-RUBBLE: contact laws of pair_style rubble, as pure functions.

   Everything here takes plain numbers and returns forces and moments, so that each law can be
   unit-tested alone; the pair style only loops over neighbours, keeps history and tallies.
   Equations follow SPEC section 2 (linear spring-dashpot normal force, stick-slip friction,
   rolling and twisting spring-dashpot-sliders scaled by (beta R)^2, cohesion c 4 (beta R)^2).

   Conventions: a contact is always evaluated from the atom with the smaller global id ("a")
   towards the other ("b"): n = (x_b - x_a)/|x_b - x_a|, u is the velocity of b relative to a at
   the contact point, and every returned force/moment acts on a (b receives the opposite force;
   the moments on b are returned separately because the lever arms differ).

   The laws are written without branches: every cap is a lane-wise choice between two computed
   values. The pair style evaluates contacts in batches with one SIMD lane per contact, and a
   branch would stop the compiler from vectorising the loop. Both sides of a choice are computed
   from safe operands, so the side not taken never produces a floating-point exception that
   matters (its value is discarded).
------------------------------------------------------------------------- */

#ifndef RUBBLE_CONTACT_H
#define RUBBLE_CONTACT_H

#include <cmath>

#if defined(__GNUC__)
#define RUBBLE_INLINE inline __attribute__((always_inline))
#else
#define RUBBLE_INLINE inline
#endif

namespace RubbleContact {

// ---------------------------------------------------------------------- small vectors

// A 3-vector passed by value. Inside the batched contact loop the compiler splits it into its
// components, one SIMD register each, so these helpers cost nothing beyond their arithmetic.
struct Vec3 {
  double x, y, z;
};
RUBBLE_INLINE Vec3 operator+(const Vec3 &a, const Vec3 &b)
{
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
RUBBLE_INLINE Vec3 operator-(const Vec3 &a, const Vec3 &b)
{
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
RUBBLE_INLINE Vec3 operator*(double s, const Vec3 &a)
{
  return {s * a.x, s * a.y, s * a.z};
}
RUBBLE_INLINE double dot(const Vec3 &a, const Vec3 &b)
{
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
RUBBLE_INLINE Vec3 cross(const Vec3 &a, const Vec3 &b)
{
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
// lane-wise choice: c ? a : b, component by component (a blend, not a branch)
RUBBLE_INLINE Vec3 select(bool c, const Vec3 &a, const Vec3 &b)
{
  return {c ? a.x : b.x, c ? a.y : b.y, c ? a.z : b.z};
}

inline double dot3(const double *a, const double *b)
{
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

// ---------------------------------------------------------------------- history layout

// Per-contact history, stored once per contact as seen from atom a (smaller id); both atoms of
// a contact keep the same copy, so nothing transforms when the roles of i and j swap.
enum HistorySlot {
  H_SLIDE = 0,    // tangential (sliding) spring delta_S, 3 components, in the contact plane
  H_ROLL = 3,     // rolling spring delta_R (angle vector), 3 components, in the contact plane
  H_TWIST = 6,    // twisting spring delta_T as the signed angle about n
  NHIST = 7
};
enum CapFlag { CAP_SLIDE = 1, CAP_ROLL = 2, CAP_TWIST = 4 };

// ---------------------------------------------------------------------- parameters

// Damping factor g with C = g sqrt(m* k): C = -2 ln(eps) sqrt(m* k / (pi^2 + ln^2 eps)).
inline double damping_factor(double eps)
{
  const double le = std::log(eps);
  return -2.0 * le / std::sqrt(M_PI * M_PI + le * le);
}

// Collision time of the damped linear spring: tau = pi sqrt(m*/k (1 + ln^2 eps / pi^2)).
inline double collision_time(double mstar, double k, double eps)
{
  const double le = std::log(eps);
  return M_PI * std::sqrt(mstar / k * (1.0 + le * le / (M_PI * M_PI)));
}

// Coefficients of one type pair. Damping coefficients depend on m*, so only the factors
// gn_sqrtk = damping_factor(eps_N) sqrt(k_N) etc. are per type pair.
struct Params {
  double kn, ks;          // normal and tangential spring constants (N/m)
  double mu_s;            // sliding friction coefficient
  double beta;            // shape parameter; beta R is the rolling/twisting lever arm
  double coh;             // cohesive strength c (Pa)
  double eps_n, eps_s;    // normal and tangential restitution
  double mu_r, mu_t;      // rolling and twisting coefficients
  double gn_sqrtk, gs_sqrtk;
  bool rolling;     // beta > 0: rolling and twisting resistance active
  bool cohesive;    // c > 0 and beta > 0
  void derive()
  {
    gn_sqrtk = damping_factor(eps_n) * std::sqrt(kn);
    gs_sqrtk = damping_factor(eps_s) * std::sqrt(ks);
    rolling = beta > 0.0;
    cohesive = coh > 0.0 && beta > 0.0;
  }
};

// The coefficients one contact evaluation reads, as plain numbers (one value per SIMD lane in
// the batched loop). `roll` is 1 when the type pair has rolling and twisting resistance and 0
// otherwise: it multiplies the time step of those springs, so that a pair without them (beta = 0)
// evaluated by the rolling kernel keeps both springs at zero, as if they were skipped.
struct Coeffs {
  double kn, ks, inv_ks, gn_sqrtk, gs_sqrtk, mu_s, beta, coh, mu_r, mu_t, roll;
};

inline Coeffs coeffs_of(const Params &p)
{
  return {p.kn,   p.ks,  1.0 / p.ks, p.gn_sqrtk, p.gs_sqrtk,           p.mu_s,
          p.beta, p.coh, p.mu_r,     p.mu_t,     p.rolling ? 1.0 : 0.0};
}

// ---------------------------------------------------------------------- geometry

// One contact as the laws see it, in the canonical orientation a -> b.
struct ContactState {
  Vec3 dx;                  // x_b - x_a
  double rsq;               // |dx|^2
  double ra, rb, ma, mb;    // radii and masses
  Vec3 dv;                  // v_b - v_a
  Vec3 wa, wb;              // angular velocities
};

struct Geometry {
  Vec3 n;           // unit normal from a to b
  double d;         // centre distance
  double delta;     // overlap r_a + r_b - d (> 0 in contact)
  double R;         // effective radius r_a r_b / (r_a + r_b)
  double la, lb;    // lever arms from the centres to the contact point
  double mstar;     // reduced mass
};

RUBBLE_INLINE Geometry contact_geometry(const ContactState &c)
{
  Geometry g;
  g.d = std::sqrt(c.rsq);
  g.delta = c.ra + c.rb - g.d;
  // one division for 1/d and for both reduced quantities
  const double sums = (c.ra + c.rb) * (c.ma + c.mb);
  const double t = 1.0 / (g.d * sums);
  const double inv = t * sums;
  const double q = t * g.d;
  g.n = inv * c.dx;
  g.R = c.ra * c.rb * (c.ma + c.mb) * q;
  // The contact point sits on the radical plane of the two spheres.
  g.la = 0.5 * (c.ra * c.ra - c.rb * c.rb + g.d * g.d) * inv;
  g.lb = g.d - g.la;
  g.mstar = c.ma * c.mb * (c.ra + c.rb) * q;
  return g;
}

// Velocity of b relative to a at the contact point: u = v_b - v_a - (l_b w_b + l_a w_a) x n.
RUBBLE_INLINE Vec3 contact_velocity(const Geometry &g, const ContactState &c)
{
  return c.dv - cross(g.lb * c.wb + g.la * c.wa, g.n);
}

// ---------------------------------------------------------------------- laws

// Normal spring-dashpot force on a along n: F_N = (-k_N delta + C_N u.n) n (SPEC 2, item 1).
inline double normal_force(double kn, double cn, double delta, double un)
{
  return -kn * delta + cn * un;
}

// Carry a stored spring vector along with the contact: project it on the current contact plane,
// restore its length, and turn it with the pair's mean spin about n by the angle phi. Keeping the
// length makes a rigid rotation of the pair load nothing (objectivity). A vector that is (almost)
// parallel to n has no defined tangential direction and is dropped.
//
// |p|^2 = (s2 - sn^2)(1 + phi^2): the factor restoring the length is known in closed form. For
// the small turns of one time step its series to second order is exact to O(x^2) with
// x = sn^2/s2 + phi^2 (< 1e-5 here, so the relative error per step stays below ~1e-15); larger
// turns take the exact square root. The common case costs no division: `inv_s2` is 1/s2 (from a
// reciprocal the caller shares between springs) and `large` is set to 1 for a turn the series
// does not cover. EXACT = false returns the series for every turn (the caller evaluates the
// contacts with `large` set again with EXACT = true, which divides and takes the exact factor).
// The flags are doubles (0 or 1) rather than bools: the vectoriser then keeps every lane-wise
// condition in one mask width.
template <bool EXACT>
RUBBLE_INLINE Vec3 transport_spring(const Vec3 &s, const Vec3 &n, double phi, double inv_s2,
                                    double &large)
{
  const double s2 = dot(s, s);
  const double sn = dot(s, n);
  Vec3 p = s - sn * n;
  p = p + phi * cross(n, p);
  const bool live = s2 > 0.0;    // a zero spring stays zero
  const double c = EXACT ? sn * sn / (live ? s2 : 1.0) : sn * sn * inv_s2;
  const double x = c + phi * phi;
  const bool beyond = live && !(x < 1.0e-5);
  large = beyond ? 1.0 : 0.0;
  const double series = 1.0 + 0.5 * c - 0.5 * phi * phi + 0.375 * c * c - 0.25 * c * phi * phi +
                        0.375 * phi * phi * phi * phi;
  double f = series;
  if (EXACT) {
    const double p2 = dot(p, p);
    // Relative tolerance: forces in SI scenes span 1e-3..1e8 N, so no absolute threshold fits.
    const bool vanish = p2 <= 1.0e-24 * s2;
    const double exact = std::sqrt((live ? s2 : 1.0) / (vanish ? 1.0 : p2));
    f = beyond ? (vanish ? 0.0 : exact) : series;
  }
  return live ? f * p : s;
}

// Reciprocals of two squared spring lengths from one division (a zero length counts as 1, its
// spring stays zero). `unsafe` is set to 1 when a length lies outside [1e-75, 1e75], where the
// product could leave the range of doubles; the caller then divides separately (EXACT above).
RUBBLE_INLINE void spring_reciprocals(double a2, double b2, double &inv_a2, double &inv_b2,
                                      double &unsafe)
{
  const double a = a2 > 0.0 ? a2 : 1.0;
  const double b = b2 > 0.0 ? b2 : 1.0;
  const double lo = a < b ? a : b, hi = a < b ? b : a;
  const bool safe = lo > 1.0e-150 && hi < 1.0e150;
  unsafe = safe ? 0.0 : 1.0;
  const double t = 1.0 / (safe ? a * b : 1.0);
  inv_a2 = t * b;
  inv_b2 = t * a;
}

// Stick-slip friction (SPEC 2, item 2). `spring` = delta_S already transported; it is advanced by
// u_S dt (dt = 0: read only), the force k_S delta_S + C_S u_S is capped at `cap` = mu_S |F_N|, and
// on sliding the spring is truncated to |k_S delta_S| = cap along the force. Returns true when
// sliding.
RUBBLE_INLINE bool sliding_force(const Coeffs &p, double cs, double cap, const Vec3 &us, double dt,
                                 Vec3 &spring, Vec3 &f)
{
  const Vec3 sp = spring + dt * us;
  const Vec3 ftrial = p.ks * sp + cs * us;
  const double f2 = dot(ftrial, ftrial);
  const bool slide = f2 > cap * cap;
  // on the cap: scale the force onto it (a zero cap leaves no force and no spring)
  const Vec3 zero = {0.0, 0.0, 0.0};
  const Vec3 fcap = select(cap > 0.0, (cap / std::sqrt(slide ? f2 : 1.0)) * ftrial, zero);
  f = select(slide, fcap, ftrial);
  spring = select(slide, p.inv_ks * fcap, sp);
  return slide;
}

// Rolling spring-dashpot-slider (SPEC 2, item 3): M = k_R delta_R + C_R w_R while
// |k_R delta_R| < M_max; at the limit M = M_max delta_R/|delta_R| and the spring stops growing.
// Returns true when the limit is active. The moment acts on a (b receives -M).
RUBBLE_INLINE bool rolling_moment(double kr, double cr, double mmax, const Vec3 &wr, double dt,
                                  Vec3 &spring, Vec3 &m)
{
  const Vec3 sp = spring + dt * wr;
  const double ksp2 = kr * kr * dot(sp, sp);
  const bool cap = ksp2 >= mmax * mmax && ksp2 > 0.0;
  // truncate: |k_R delta_R| = M_max
  const Vec3 spcap = (mmax / std::sqrt(cap ? ksp2 : 1.0)) * sp;
  spring = select(cap, spcap, sp);
  m = select(cap, kr * spcap, kr * sp + cr * wr);
  return cap;
}

// Twisting spring-dashpot-slider (SPEC 2, item 4) about n, scalar form: returns the moment
// component along n on a; `angle` is delta_T, advanced by wt dt (dt = 0: read only).
RUBBLE_INLINE double twisting_moment(double kt, double ct, double mmax, double wt, double dt,
                                     double &angle, bool &cap)
{
  const double th = angle + wt * dt;
  cap = std::fabs(kt * th) >= mmax && th != 0.0;
  const double thcap = std::copysign(mmax / (cap ? kt : 1.0), th);
  angle = cap ? thcap : th;
  return cap ? kt * thcap : kt * th + ct * wt;
}

// Cohesive force magnitude (SPEC 2, item 5): c A_eff with A_eff = 4 (beta R)^2, towards b,
// only while in contact.
RUBBLE_INLINE double cohesion_area(double beta, double R)
{
  const double br = beta * R;
  return 4.0 * br * br;
}

// Elastic energy held by the sliding, rolling and twisting springs of a stored history.
inline double spring_energy(const Params &p, double ra, double rb, const double *hist)
{
  double e = 0.5 * p.ks * dot3(hist + H_SLIDE, hist + H_SLIDE);
  if (p.rolling) {
    const double br = p.beta * ra * rb / (ra + rb);
    const double br2 = br * br;
    e += 0.5 * p.kn * br2 * dot3(hist + H_ROLL, hist + H_ROLL);
    e += p.ks * br2 * hist[H_TWIST] * hist[H_TWIST];
  }
  return e;
}

// ---------------------------------------------------------------------- one whole contact

struct Springs {
  Vec3 slide;      // delta_S
  Vec3 roll;       // delta_R
  double twist;    // delta_T
};

struct Result {
  Vec3 f;                     // total contact force on a
  Vec3 ta;                    // torque on a (lever arm + rolling + twisting)
  Vec3 tb;                    // torque on b
  double fn;                  // spring-dashpot normal force, compressive positive (= -F_N . n)
  double fn_total;            // fn minus cohesion: total normal force, compressive positive
  Vec3 ft;                    // tangential force on a
  Vec3 mr;                    // rolling moment on a
  Vec3 mt;                    // twisting moment on a
  double area;                // A_eff
  double energy;              // elastic energy of the springs minus the cohesion work c A_eff delta
  bool slide, roll, twist;    // which caps are active
  double rare;                // > 0: EXACT = false could not evaluate this contact exactly
};

// Evaluate one contact in the canonical orientation a -> b. `h` holds the springs; with
// ADVANCE = false (setup of a run) they are read but not changed. ROLLING = false skips rolling,
// twisting and cohesion (all type pairs have beta = 0), COHESIVE = false skips cohesion;
// ENERGY = false leaves r.energy unset. EXACT = false is the division-sparing form: it sets
// r.rare for a contact it cannot evaluate exactly (a large turn of a spring, an extreme spring
// length), and such a contact must be evaluated again with EXACT = true. (The switches are
// template arguments rather than run-time flags so that the batched loop holds no branch.)
template <bool ROLLING, bool COHESIVE, bool ADVANCE, bool ENERGY, bool EXACT>
RUBBLE_INLINE void evaluate_contact(const Coeffs &p, const ContactState &c, double dt, Springs &h,
                                    Geometry &g, Result &r)
{
  g = contact_geometry(c);
  const Vec3 &n = g.n;
  const Vec3 u = contact_velocity(g, c);
  const double un = dot(u, n);
  const Vec3 us = u - un * n;

  const double sqm = std::sqrt(g.mstar);
  const double cn = p.gn_sqrtk * sqm;
  const double cs = p.gs_sqrtk * sqm;

  const double fnn = normal_force(p.kn, cn, g.delta, un);    // along n, on a
  const double fabs_n = std::fabs(fnn);
  r.fn = -fnn;

  // Mean spin of the pair about n turns the stored springs with the contact.
  const double dta = ADVANCE ? dt : 0.0;
  const double phi = 0.5 * (dot(c.wa, n) + dot(c.wb, n)) * dta;

  const Springs old = h;
  double inv_s2 = 0.0, inv_r2 = 0.0, unsafe = 0.0;
  if (ADVANCE && !EXACT) {
    const double s2 = dot(h.slide, h.slide);
    if (ROLLING) {
      spring_reciprocals(s2, dot(h.roll, h.roll), inv_s2, inv_r2, unsafe);
    } else {
      const double a = s2 > 0.0 ? s2 : 1.0;
      unsafe = (a > 1.0e-300 && a < 1.0e300) ? 0.0 : 1.0;
      inv_s2 = 1.0 / a;
    }
  }
  double large_s = 0.0, large_r = 0.0;
  if (ADVANCE) h.slide = transport_spring<EXACT>(h.slide, n, phi, inv_s2, large_s);
  r.slide = sliding_force(p, cs, p.mu_s * fabs_n, us, dta, h.slide, r.ft);

  r.f = fnn * n + r.ft;

  // Tangential force acts at the contact point: lever l_a n for a, -l_b n for b (force -F).
  const Vec3 nxf = cross(n, r.ft);
  r.ta = g.la * nxf;
  r.tb = g.lb * nxf;

  // The energy of a step that does not advance is that of the springs as stored.
  if (ENERGY) {
    const Vec3 se = ADVANCE ? h.slide : old.slide;
    r.energy = 0.5 * p.kn * g.delta * g.delta + 0.5 * p.ks * dot(se, se);
  }
  r.mr = {0.0, 0.0, 0.0};
  r.mt = {0.0, 0.0, 0.0};
  r.area = 0.0;
  r.roll = r.twist = false;

  if (ROLLING) {
    const double br = p.beta * g.R;
    const double br2 = br * br;
    const Vec3 wrel = c.wb - c.wa;
    const double wn = dot(wrel, n);
    const Vec3 wr = wrel - wn * n;
    const double dtr = dta * p.roll;

    if (ADVANCE) h.roll = transport_spring<EXACT>(h.roll, n, phi, inv_r2, large_r);
    const double kr = p.kn * br2;
    r.roll = rolling_moment(kr, cn * br2, p.mu_r * br * fabs_n, wr, dtr, h.roll, r.mr);

    const double kt = 2.0 * p.ks * br2;
    const double mtn = twisting_moment(kt, 2.0 * cs * br2, p.mu_t * br * p.mu_s * fabs_n, wn, dtr,
                                       h.twist, r.twist);
    r.mt = mtn * n;

    const Vec3 m = r.mr + r.mt;
    r.ta = r.ta + m;
    r.tb = r.tb - m;
    if (ENERGY) {
      const Vec3 sr = ADVANCE ? h.roll : old.roll;
      const double st = ADVANCE ? h.twist : old.twist;
      r.energy += 0.5 * kr * dot(sr, sr) + 0.5 * kt * st * st;
    }
    r.area = cohesion_area(p.beta, g.R);
  }
  r.rare = EXACT ? 0.0 : large_s + large_r + unsafe;
  r.fn_total = r.fn;
  if (COHESIVE) {
    const double fc = p.coh * r.area;    // towards b: +n on a
    r.f = r.f + fc * n;
    r.fn_total -= fc;
    if (ENERGY) r.energy -= fc * g.delta;
  }
}

}    // namespace RubbleContact

#endif
