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
------------------------------------------------------------------------- */

#ifndef RUBBLE_CONTACT_H
#define RUBBLE_CONTACT_H

#include <cmath>

namespace RubbleContact {

// ---------------------------------------------------------------------- small vector helpers

inline double dot3(const double *a, const double *b)
{
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
inline void cross3(const double *a, const double *b, double *c)
{
  c[0] = a[1] * b[2] - a[2] * b[1];
  c[1] = a[2] * b[0] - a[0] * b[2];
  c[2] = a[0] * b[1] - a[1] * b[0];
}
inline double len3(const double *a)
{
  return std::sqrt(dot3(a, a));
}
inline void scale3(double s, double *a)
{
  a[0] *= s;
  a[1] *= s;
  a[2] *= s;
}
inline void zero3(double *a)
{
  a[0] = a[1] = a[2] = 0.0;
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
  bool rolling;           // beta > 0: rolling and twisting resistance active
  bool cohesive;          // c > 0 and beta > 0
  void derive()
  {
    gn_sqrtk = damping_factor(eps_n) * std::sqrt(kn);
    gs_sqrtk = damping_factor(eps_s) * std::sqrt(ks);
    rolling = beta > 0.0;
    cohesive = coh > 0.0 && beta > 0.0;
  }
};

// ---------------------------------------------------------------------- geometry

struct Geometry {
  double n[3];        // unit normal from a to b
  double d;           // centre distance
  double delta;       // overlap r_a + r_b - d (> 0 in contact)
  double R;           // effective radius r_a r_b / (r_a + r_b)
  double la, lb;      // lever arms from the centres to the contact point
  double mstar;       // reduced mass
};

inline void contact_geometry(const double *xa, const double *xb, double ra, double rb, double ma,
                             double mb, Geometry &__restrict g)
{
  const double dx[3] = {xb[0] - xa[0], xb[1] - xa[1], xb[2] - xa[2]};
  g.d = len3(dx);
  const double inv = 1.0 / g.d;
  g.n[0] = dx[0] * inv;
  g.n[1] = dx[1] * inv;
  g.n[2] = dx[2] * inv;
  g.delta = ra + rb - g.d;
  // one division for both reduced quantities
  const double q = 1.0 / ((ra + rb) * (ma + mb));
  g.R = ra * rb * (ma + mb) * q;
  // The contact point sits on the radical plane of the two spheres.
  g.la = 0.5 * (ra * ra - rb * rb + g.d * g.d) * inv;
  g.lb = g.d - g.la;
  g.mstar = ma * mb * (ra + rb) * q;
}

// Velocity of b relative to a at the contact point: u = v_b - v_a - (l_b w_b + l_a w_a) x n.
inline void contact_velocity(const Geometry &g, const double *va, const double *vb,
                             const double *wa, const double *wb, double *u)
{
  const double s[3] = {g.lb * wb[0] + g.la * wa[0], g.lb * wb[1] + g.la * wa[1],
                       g.lb * wb[2] + g.la * wa[2]};
  double sxn[3];
  cross3(s, g.n, sxn);
  u[0] = vb[0] - va[0] - sxn[0];
  u[1] = vb[1] - va[1] - sxn[1];
  u[2] = vb[2] - va[2] - sxn[2];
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
inline void transport_spring(double *s, const double *n, double phi)
{
  const double s2 = dot3(s, s);
  if (s2 == 0.0) return;
  const double sn = dot3(s, n);
  double p[3] = {s[0] - sn * n[0], s[1] - sn * n[1], s[2] - sn * n[2]};
  double nxp[3];
  cross3(n, p, nxp);
  p[0] += phi * nxp[0];
  p[1] += phi * nxp[1];
  p[2] += phi * nxp[2];
  // |p|^2 = (s2 - sn^2)(1 + phi^2): the factor restoring the length is known in closed form.
  // For the small turns of one time step its series to second order is exact to O(x^2) with
  // x = sn^2/s2 + phi^2 (< 1e-5 here, so the relative error per step stays below ~1e-15); larger
  // turns take the exact square root.
  const double c = sn * sn / s2;
  const double x = c + phi * phi;
  double f;
  if (x < 1.0e-5) {
    f = 1.0 + 0.5 * c - 0.5 * phi * phi + 0.375 * c * c - 0.25 * c * phi * phi +
        0.375 * phi * phi * phi * phi;
  } else {
    const double p2 = dot3(p, p);
    // Relative tolerance: forces in SI scenes span 1e-3..1e8 N, so no absolute threshold fits.
    if (p2 <= 1.0e-24 * s2) {
      zero3(s);
      return;
    }
    f = std::sqrt(s2 / p2);
  }
  s[0] = p[0] * f;
  s[1] = p[1] * f;
  s[2] = p[2] * f;
}

// Stick-slip friction (SPEC 2, item 2). spring = delta_S already transported; it is advanced by
// u_S dt, the force k_S delta_S + C_S u_S is capped at `cap` = mu_S |F_N|, and on sliding the
// spring is truncated to |k_S delta_S| = cap along the force. Returns true when sliding.
inline bool sliding_force(double ks, double cs, double cap, const double *us, double dt,
                          bool advance, double *spring, double *f)
{
  double sp[3] = {spring[0], spring[1], spring[2]};
  if (advance) {
    sp[0] += us[0] * dt;
    sp[1] += us[1] * dt;
    sp[2] += us[2] * dt;
  }
  f[0] = ks * sp[0] + cs * us[0];
  f[1] = ks * sp[1] + cs * us[1];
  f[2] = ks * sp[2] + cs * us[2];
  const double f2 = dot3(f, f);
  bool slide = false;
  if (f2 > cap * cap) {
    slide = true;
    if (cap > 0.0) {
      const double s = cap / std::sqrt(f2);
      scale3(s, f);
      const double q = 1.0 / ks;
      sp[0] = f[0] * q;
      sp[1] = f[1] * q;
      sp[2] = f[2] * q;
    } else {
      zero3(f);
      zero3(sp);
    }
  }
  if (advance) {
    spring[0] = sp[0];
    spring[1] = sp[1];
    spring[2] = sp[2];
  }
  return slide;
}

// Rolling spring-dashpot-slider (SPEC 2, item 3): M = k_R delta_R + C_R w_R while
// |k_R delta_R| < M_max; at the limit M = M_max delta_R/|delta_R| and the spring stops growing.
// Returns true when the limit is active. The moment acts on a (b receives -M).
inline bool rolling_moment(double kr, double cr, double mmax, const double *wr, double dt,
                           bool advance, double *spring, double *m)
{
  double sp[3] = {spring[0], spring[1], spring[2]};
  if (advance) {
    sp[0] += wr[0] * dt;
    sp[1] += wr[1] * dt;
    sp[2] += wr[2] * dt;
  }
  bool cap = false;
  const double ksp2 = kr * kr * dot3(sp, sp);
  if (ksp2 >= mmax * mmax && ksp2 > 0.0) {
    cap = true;
    const double s = mmax / std::sqrt(ksp2);    // truncate: |k_R delta_R| = M_max
    scale3(s, sp);
    m[0] = kr * sp[0];
    m[1] = kr * sp[1];
    m[2] = kr * sp[2];
  } else {
    m[0] = kr * sp[0] + cr * wr[0];
    m[1] = kr * sp[1] + cr * wr[1];
    m[2] = kr * sp[2] + cr * wr[2];
  }
  if (advance) {
    spring[0] = sp[0];
    spring[1] = sp[1];
    spring[2] = sp[2];
  }
  return cap;
}

// Twisting spring-dashpot-slider (SPEC 2, item 4) about n, scalar form: returns the moment
// component along n on a; `angle` is delta_T.
inline double twisting_moment(double kt, double ct, double mmax, double wt, double dt, bool advance,
                              double &angle, bool &cap)
{
  double th = advance ? angle + wt * dt : angle;
  double m;
  if (std::fabs(kt * th) >= mmax && th != 0.0) {
    cap = true;
    th = std::copysign(mmax / kt, th);
    m = kt * th;
  } else {
    cap = false;
    m = kt * th + ct * wt;
  }
  if (advance) angle = th;
  return m;
}

// Cohesive force magnitude (SPEC 2, item 5): c A_eff with A_eff = 4 (beta R)^2, towards b,
// only while in contact.
inline double cohesion_area(double beta, double R)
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

struct Result {
  double f[3];         // total contact force on a
  double ta[3];        // torque on a (lever arm + rolling + twisting)
  double tb[3];        // torque on b
  double fn;           // spring-dashpot normal force, compressive positive (= -F_N . n)
  double fn_total;     // fn minus cohesion: total normal force, compressive positive
  double ft[3];        // tangential force on a
  double mr[3];        // rolling moment on a
  double mt[3];        // twisting moment on a
  double area;         // A_eff
  double energy;       // elastic energy of the springs minus the cohesion work c A_eff delta
  int flags;           // CapFlag bits
};

// Evaluate one contact in the canonical orientation a -> b. `hist` (NHIST doubles) holds the
// springs; with advance = false (setup of a run) the springs are read but not changed.
#if defined(__GNUC__)
#define RUBBLE_HOT_INLINE inline __attribute__((always_inline))
#else
#define RUBBLE_HOT_INLINE inline
#endif

RUBBLE_HOT_INLINE void evaluate_contact(const Params &p, const Geometry &g, const double *va_in,
                             const double *vb_in, const double *wa_in, const double *wb_in,
                             double dt, bool advance, double *__restrict hist,
                             Result &__restrict r, bool want_energy = true)
{
  // Local copies: the outputs below are doubles too, and without them the compiler would have
  // to assume every store may change the inputs and reload them.
  const double va[3] = {va_in[0], va_in[1], va_in[2]};
  const double vb[3] = {vb_in[0], vb_in[1], vb_in[2]};
  const double wa[3] = {wa_in[0], wa_in[1], wa_in[2]};
  const double wb[3] = {wb_in[0], wb_in[1], wb_in[2]};
  const double *n = g.n;
  double u[3];
  contact_velocity(g, va, vb, wa, wb, u);
  const double un = dot3(u, n);
  const double us[3] = {u[0] - un * n[0], u[1] - un * n[1], u[2] - un * n[2]};

  const double sqm = std::sqrt(g.mstar);
  const double cn = p.gn_sqrtk * sqm;
  const double cs = p.gs_sqrtk * sqm;

  const double fnn = normal_force(p.kn, cn, g.delta, un);    // along n, on a
  const double fabs_n = std::fabs(fnn);
  r.fn = -fnn;
  r.flags = 0;

  // Mean spin of the pair about n turns the stored springs with the contact.
  const double phi = advance ? 0.5 * (dot3(wa, n) + dot3(wb, n)) * dt : 0.0;

  double *sslide = hist + H_SLIDE;
  if (advance) transport_spring(sslide, n, phi);
  if (sliding_force(p.ks, cs, p.mu_s * fabs_n, us, dt, advance, sslide, r.ft))
    r.flags |= CAP_SLIDE;

  r.f[0] = fnn * n[0] + r.ft[0];
  r.f[1] = fnn * n[1] + r.ft[1];
  r.f[2] = fnn * n[2] + r.ft[2];

  // Tangential force acts at the contact point: lever l_a n for a, -l_b n for b (force -F).
  double nxf[3];
  cross3(n, r.ft, nxf);
  r.ta[0] = g.la * nxf[0];
  r.ta[1] = g.la * nxf[1];
  r.ta[2] = g.la * nxf[2];
  r.tb[0] = g.lb * nxf[0];
  r.tb[1] = g.lb * nxf[1];
  r.tb[2] = g.lb * nxf[2];

  double e = want_energy ? 0.5 * p.kn * g.delta * g.delta + 0.5 * p.ks * dot3(sslide, sslide)
                         : 0.0;
  zero3(r.mr);
  zero3(r.mt);
  r.area = 0.0;

  if (p.rolling) {
    const double br = p.beta * g.R;
    const double br2 = br * br;
    const double wrel[3] = {wb[0] - wa[0], wb[1] - wa[1], wb[2] - wa[2]};
    const double wn = dot3(wrel, n);
    const double wr[3] = {wrel[0] - wn * n[0], wrel[1] - wn * n[1], wrel[2] - wn * n[2]};

    double *sroll = hist + H_ROLL;
    if (advance) transport_spring(sroll, n, phi);
    const double kr = p.kn * br2;
    if (rolling_moment(kr, cn * br2, p.mu_r * br * fabs_n, wr, dt, advance, sroll, r.mr))
      r.flags |= CAP_ROLL;

    const double kt = 2.0 * p.ks * br2;
    bool tcap = false;
    const double mtn = twisting_moment(kt, 2.0 * cs * br2, p.mu_t * br * p.mu_s * fabs_n, wn, dt,
                                       advance, hist[H_TWIST], tcap);
    if (tcap) r.flags |= CAP_TWIST;
    r.mt[0] = mtn * n[0];
    r.mt[1] = mtn * n[1];
    r.mt[2] = mtn * n[2];

    for (int k = 0; k < 3; ++k) {
      const double m = r.mr[k] + r.mt[k];
      r.ta[k] += m;
      r.tb[k] -= m;
    }
    if (want_energy)
      e += 0.5 * kr * dot3(sroll, sroll) + 0.5 * kt * hist[H_TWIST] * hist[H_TWIST];

    r.area = cohesion_area(p.beta, g.R);
  }
  r.fn_total = r.fn;
  if (p.cohesive) {
    const double fc = p.coh * r.area;    // towards b: +n on a
    r.f[0] += fc * n[0];
    r.f[1] += fc * n[1];
    r.f[2] += fc * n[2];
    r.fn_total -= fc;
    e -= fc * g.delta;
  }
  r.energy = e;
}

}    // namespace RubbleContact

#endif
