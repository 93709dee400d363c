/* ----------------------------------------------------------------------
   USER-RUBBLE: pair_style rubble, the batched contact loop (the default; see pair_rubble.h).

   The neighbour list is walked in batches of up to BATCH touching pairs: a gather pass copies
   what the laws read into the columns of a ContactBatch, the lane-wise laws of
   rubble_contact_batch.h run over the batch with one SIMD lane per contact, and a scatter pass
   adds forces and torques and stores the history back. It computes what the plain loop of
   pair_rubble.cpp computes (`pair_style rubble kernel scalar`), to round-off, about twice as
   fast. This file is compiled with -fopenmp-simd -fno-math-errno -fno-trapping-math (see
   CMakeLists.txt).

   pair_rubble_batch_avx512.cpp includes this file with RUBBLE_BATCH_ISA 1 and compiles it for
   x86-64-v4: the loop and its kernels (the templates with an ISA argument) exist twice, and
   compute_batched, here, chooses the AVX-512 ones at run time where the CPU has them. Everything
   else is compiled here only (RUBBLE_BATCH_ISA 0).
------------------------------------------------------------------------- */

#include "pair_rubble.h"

#include "atom.h"
#include "fix_rubble_history.h"
#include "neigh_list.h"
#include "update.h"

#include "rubble_contact_batch.h"

#include <cmath>
#include <cstring>

#if defined(__AVX2__)
#include <immintrin.h>
#endif

#ifndef RUBBLE_BATCH_ISA
#define RUBBLE_BATCH_ISA 0
#endif

using namespace LAMMPS_NS;
using namespace RubbleContact;
using Lanes::Coeffs;

/* ----------------------------------------------------------------------
   the batch: columns of what the laws read and return, one entry per touching pair
------------------------------------------------------------------------- */

namespace {
// Contacts per batch: the columns a step without output touches (about 50) then fill 25 kB,
// which stays in the L1 cache between the three passes. A multiple of 8, so that a padded batch
// fills whole SIMD vectors of any width up to 8 doubles.
constexpr int BATCH = 64;
// how many contacts ahead the gather pass asks for the memory it will read
constexpr int PREFETCH = 16;

// a hint to the cache (GCC and Clang; nothing elsewhere): `for_write` if the line will be
// written
inline void prefetch(const void *p, bool for_write = false)
{
#if defined(__GNUC__)
  if (for_write)
    __builtin_prefetch(p, 1);
  else
    __builtin_prefetch(p, 0);
#else
  (void) p;
  (void) for_write;
#endif
}

// ---- the springs between their rows in the history store (NHIST doubles per neighbour-list
// entry) and the batch's columns (one column per double). Each is a transpose of a block of
// contacts: with AVX-512 eight rows at a time (an 8 x 8 block and a 2 x 8 one), with AVX2 four
// (two 4 x 4 and a 2 x 4); any other build, and the contacts of a batch past the last whole
// block, copy one double at a time. Only the order of the copies differs: the values are the
// same bits either way.
#if defined(__AVX512F__) && defined(__AVX512DQ__)
constexpr int HIST_BLOCK = 8;
#elif defined(__AVX2__)
constexpr int HIST_BLOCK = 4;
#else
constexpr int HIST_BLOCK = 1;
#endif

#if defined(__AVX512F__) && defined(__AVX512DQ__)
// (GCC 12 warns of an uninitialised pass-through operand inside its own AVX-512 intrinsics
// headers when these are inlined, a false positive: GCC bug 105593)
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
// v[0..7] <- their transpose (an 8 x 8 block of doubles; the transpose is its own inverse)
inline void transpose8(__m512d v[8])
{
  const __m512i lo = _mm512_set_epi64(13, 12, 5, 4, 9, 8, 1, 0);
  const __m512i hi = _mm512_set_epi64(15, 14, 7, 6, 11, 10, 3, 2);
  __m512d t[8], u[8];
  for (int q = 0; q < 4; ++q) {
    t[2 * q] = _mm512_unpacklo_pd(v[2 * q], v[2 * q + 1]);
    t[2 * q + 1] = _mm512_unpackhi_pd(v[2 * q], v[2 * q + 1]);
  }
  for (int h = 0; h < 2; ++h) {    // rows 0-3, then 4-7
    u[4 * h] = _mm512_permutex2var_pd(t[4 * h], lo, t[4 * h + 2]);
    u[4 * h + 1] = _mm512_permutex2var_pd(t[4 * h + 1], lo, t[4 * h + 3]);
    u[4 * h + 2] = _mm512_permutex2var_pd(t[4 * h], hi, t[4 * h + 2]);
    u[4 * h + 3] = _mm512_permutex2var_pd(t[4 * h + 1], hi, t[4 * h + 3]);
  }
  for (int c = 0; c < 4; ++c) {
    v[c] = _mm512_shuffle_f64x2(u[c], u[c + 4], 0x44);
    v[c + 4] = _mm512_shuffle_f64x2(u[c], u[c + 4], 0xee);
  }
}

// doubles 8 and 9 of four rows, side by side: (r0[8], r0[9], r1[8], r1[9], ..., r3[9]), and back
inline __m512d load_tails4(const double *const row[4])
{
  const __m256d lo = _mm256_insertf128_pd(_mm256_castpd128_pd256(_mm_loadu_pd(row[0] + 8)),
                                          _mm_loadu_pd(row[1] + 8), 1);
  const __m256d hi = _mm256_insertf128_pd(_mm256_castpd128_pd256(_mm_loadu_pd(row[2] + 8)),
                                          _mm_loadu_pd(row[3] + 8), 1);
  return _mm512_insertf64x4(_mm512_castpd256_pd512(lo), hi, 1);
}

inline void store_tails4(__m512d v, double *const row[4])
{
  _mm_storeu_pd(row[0] + 8, _mm512_extractf64x2_pd(v, 0));
  _mm_storeu_pd(row[1] + 8, _mm512_extractf64x2_pd(v, 1));
  _mm_storeu_pd(row[2] + 8, _mm512_extractf64x2_pd(v, 2));
  _mm_storeu_pd(row[3] + 8, _mm512_extractf64x2_pd(v, 3));
}

inline void rows_to_columns(const double *const row[8], double *col0, int stride)
{
  __m512d v[8];
  for (int k = 0; k < 8; ++k) v[k] = _mm512_loadu_pd(row[k]);
  transpose8(v);
  for (int c = 0; c < 8; ++c) _mm512_storeu_pd(col0 + c * stride, v[c]);
  // doubles 8 and 9 of each row
  const __m512d a = load_tails4(row), b = load_tails4(row + 4);
  const __m512i even = _mm512_set_epi64(14, 12, 10, 8, 6, 4, 2, 0);
  const __m512i odd = _mm512_set_epi64(15, 13, 11, 9, 7, 5, 3, 1);
  _mm512_storeu_pd(col0 + 8 * stride, _mm512_permutex2var_pd(a, even, b));
  _mm512_storeu_pd(col0 + 9 * stride, _mm512_permutex2var_pd(a, odd, b));
}

inline void columns_to_rows(const double *col0, int stride, double *const row[8])
{
  __m512d v[8];
  for (int c = 0; c < 8; ++c) v[c] = _mm512_loadu_pd(col0 + c * stride);
  transpose8(v);
  for (int k = 0; k < 8; ++k) _mm512_storeu_pd(row[k], v[k]);
  const __m512d c8 = _mm512_loadu_pd(col0 + 8 * stride);
  const __m512d c9 = _mm512_loadu_pd(col0 + 9 * stride);
  const __m512d a = _mm512_permutex2var_pd(c8, _mm512_set_epi64(11, 3, 10, 2, 9, 1, 8, 0), c9);
  const __m512d b = _mm512_permutex2var_pd(c8, _mm512_set_epi64(15, 7, 14, 6, 13, 5, 12, 4), c9);
  store_tails4(a, row);
  store_tails4(b, row + 4);
}
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif
#elif defined(__AVX2__)
// v[0..3] <- their transpose (a 4 x 4 block of doubles; its own inverse)
inline void transpose4(__m256d v[4])
{
  const __m256d t0 = _mm256_unpacklo_pd(v[0], v[1]), t1 = _mm256_unpackhi_pd(v[0], v[1]);
  const __m256d t2 = _mm256_unpacklo_pd(v[2], v[3]), t3 = _mm256_unpackhi_pd(v[2], v[3]);
  v[0] = _mm256_permute2f128_pd(t0, t2, 0x20);
  v[1] = _mm256_permute2f128_pd(t1, t3, 0x20);
  v[2] = _mm256_permute2f128_pd(t0, t2, 0x31);
  v[3] = _mm256_permute2f128_pd(t1, t3, 0x31);
}

inline void rows_to_columns(const double *const row[4], double *col0, int stride)
{
  for (int o = 0; o < 8; o += 4) {
    __m256d v[4];
    for (int k = 0; k < 4; ++k) v[k] = _mm256_loadu_pd(row[k] + o);
    transpose4(v);
    for (int c = 0; c < 4; ++c) _mm256_storeu_pd(col0 + (o + c) * stride, v[c]);
  }
  const __m256d a = _mm256_insertf128_pd(_mm256_castpd128_pd256(_mm_loadu_pd(row[0] + 8)),
                                         _mm_loadu_pd(row[2] + 8), 1);
  const __m256d b = _mm256_insertf128_pd(_mm256_castpd128_pd256(_mm_loadu_pd(row[1] + 8)),
                                         _mm_loadu_pd(row[3] + 8), 1);
  _mm256_storeu_pd(col0 + 8 * stride, _mm256_unpacklo_pd(a, b));
  _mm256_storeu_pd(col0 + 9 * stride, _mm256_unpackhi_pd(a, b));
}

inline void columns_to_rows(const double *col0, int stride, double *const row[4])
{
  for (int o = 0; o < 8; o += 4) {
    __m256d v[4];
    for (int c = 0; c < 4; ++c) v[c] = _mm256_loadu_pd(col0 + (o + c) * stride);
    transpose4(v);
    for (int k = 0; k < 4; ++k) _mm256_storeu_pd(row[k] + o, v[k]);
  }
  const __m256d c8 = _mm256_loadu_pd(col0 + 8 * stride);
  const __m256d c9 = _mm256_loadu_pd(col0 + 9 * stride);
  const __m256d a = _mm256_unpacklo_pd(c8, c9), b = _mm256_unpackhi_pd(c8, c9);
  _mm_storeu_pd(row[0] + 8, _mm256_castpd256_pd128(a));
  _mm_storeu_pd(row[2] + 8, _mm256_extractf128_pd(a, 1));
  _mm_storeu_pd(row[1] + 8, _mm256_castpd256_pd128(b));
  _mm_storeu_pd(row[3] + 8, _mm256_extractf128_pd(b, 1));
}
#endif

// columns col0[s * stride + k] <- hist[e[k] * NHIST + s], for k < n (and back)
inline void gather_springs(const double *hist, const int *e, int n, double *col0, int stride)
{
  int k = 0;
#if defined(__AVX2__)
  static_assert(NHIST == 10, "the block copies are written for 10 doubles of springs");
  for (; k + HIST_BLOCK <= n; k += HIST_BLOCK) {
    const double *row[HIST_BLOCK];
    for (int q = 0; q < HIST_BLOCK; ++q) row[q] = hist + (bigint) e[k + q] * NHIST;
    rows_to_columns(row, col0 + k, stride);
  }
#endif
  for (; k < n; ++k) {
    const double *h = hist + (bigint) e[k] * NHIST;
    for (int s = 0; s < NHIST; ++s) col0[s * stride + k] = h[s];
  }
}

inline void scatter_springs(const double *col0, int stride, const int *e, int n, double *hist)
{
  int k = 0;
#if defined(__AVX2__)
  for (; k + HIST_BLOCK <= n; k += HIST_BLOCK) {
    double *row[HIST_BLOCK];
    for (int q = 0; q < HIST_BLOCK; ++q) row[q] = hist + (bigint) e[k + q] * NHIST;
    columns_to_rows(col0 + k, stride, row);
  }
#endif
  for (; k < n; ++k) {
    double *h = hist + (bigint) e[k] * NHIST;
    for (int s = 0; s < NHIST; ++s) h[s] = col0[s * stride + k];
  }
}

// clang-format off
enum BatchColumn {
  // gathered, in the orientation of the neighbour list (i, j)
  C_DX, C_DY, C_DZ,                   // x_i - x_j
  C_RSQ,                              // |x_i - x_j|^2
  C_RI, C_RJ, C_MI, C_MJ,             // radii and masses
  C_DVX, C_DVY, C_DVZ,                // v_j - v_i
  C_WIX, C_WIY, C_WIZ,                // spin of i
  C_WJX, C_WJY, C_WJZ,                // spin of j
  C_SIGN,                             // +1 if i has the smaller id (i is "a"), -1 otherwise
  C_HIST,                             // NHIST columns of springs, in and out (orientation a, b)
  C_KN = C_HIST + NHIST,              // coefficients of the type pair (Coeffs, in its order),
  C_KS, C_INV_KS, C_GN, C_GS, C_MU_S, //   filled once if all type pairs are alike
  C_BETA, C_COH, C_MU_R, C_MU_T, C_ROLL, C_LEVER, C_RESET,
  C_NGATHER,                          // the columns above are inputs (copied when padding)
  // results, in the orientation (i, j)
  C_FX = C_NGATHER, C_FY, C_FZ,       // force on i
  C_TIX, C_TIY, C_TIZ,                // torque on i
  C_TJX, C_TJY, C_TJZ,                // torque on j
  C_DELTA,                            // overlap
  C_RARE,                             // > 0: evaluate again with the exact kernel
  C_ENERGY,                           // DETAILED and SETUP kernels only
  // DETAILED and SETUP kernels only, for compute rubble/contacts, orientation (a, b)
  C_NX, C_NY, C_NZ, C_LA, C_FN, C_FN_TOTAL, C_FTX, C_FTY, C_FTZ, C_MRX, C_MRY, C_MRZ,
  C_MTX, C_MTY, C_MTZ, C_AREA, C_FLAGS,
  NCOLUMN
};
// clang-format on

// What a kernel computes: STEP advances the springs and returns forces and torques; DETAILED
// also the energy and what compute rubble/contacts records; SETUP is DETAILED without advancing
// the springs (the setup of a run).
enum KernelMode { STEP, DETAILED, SETUP };
}    // namespace

struct PairRubble::ContactBatch {
  alignas(64) double col[NCOLUMN][BATCH];
  int i[BATCH], j[BATCH], e[BATCH];    // atoms and neighbour-list entry of each contact
};

/* ----------------------------------------------------------------------
   per type pair coefficients in the form the kernel reads, and which kernel the scene needs
------------------------------------------------------------------------- */

#if RUBBLE_BATCH_ISA == 0
void PairRubble::prepare_coeffs()
{
  const int n = atom->ntypes + 1;
  delete[] coeffs;
  coeffs = new Coeffs[n * n];
  any_rolling = any_cohesive = false;
  coeffs_uniform = true;
  const Coeffs &first = coeffs[n + 1];
  for (int i = 1; i < n; ++i)
    for (int j = 1; j < n; ++j) {
      const Params &p = params[i][j];
      coeffs[i * n + j] = Lanes::coeffs_of(p);
      any_rolling = any_rolling || p.rolling;
      any_cohesive = any_cohesive || p.cohesive;
      if (i > 1 || j > 1)
        coeffs_uniform = coeffs_uniform && memcmp(&coeffs[i * n + j], &first, sizeof(Coeffs)) == 0;
    }
  // With one set of coefficients the columns are filled here, once, and never gathered.
  if (coeffs_uniform) {
    const double *c = &first.kn;
    for (int s = 0; s < C_NGATHER - C_KN; ++s)
      for (int k = 0; k < BATCH; ++k) batch->col[C_KN + s][k] = c[s];
  }
  coeffs_ready = true;
}
#endif

namespace {
// One lane of the batched kernel: contact k of the batch. It is a function of its own so that
// its locals are introduced by inlining, after the simd loop has been lowered, and become
// vector registers rather than per-lane arrays in memory.
template <int ROLLING, int COHESIVE, int MODE, int EXACT>
RUBBLE_INLINE double evaluate_lane(double (*__restrict col)[BATCH], int k, double dt)
{
  constexpr bool ADVANCE = MODE != SETUP;
  constexpr bool DETAIL = MODE != STEP;
  // Swap into the canonical orientation a -> b (a = smaller id). Negating a difference and
  // choosing between two values are exact, so a contact that straddles two processors
  // gets bit-identical inputs on both, whichever of its atoms is i there.
  const double sg = col[C_SIGN][k];
  const bool ifirst = sg > 0.0;
  Lanes::State c;
  c.dx = {-sg * col[C_DX][k], -sg * col[C_DY][k], -sg * col[C_DZ][k]};
  c.rsq = col[C_RSQ][k];
  // (load both, then choose: a conditional load would be a branch)
  const double ri = col[C_RI][k], rj = col[C_RJ][k], mi = col[C_MI][k], mj = col[C_MJ][k];
  c.ra = ifirst ? ri : rj;
  c.rb = ifirst ? rj : ri;
  c.ma = ifirst ? mi : mj;
  c.mb = ifirst ? mj : mi;
  c.dv = {sg * col[C_DVX][k], sg * col[C_DVY][k], sg * col[C_DVZ][k]};
  const Vec3 wi = {col[C_WIX][k], col[C_WIY][k], col[C_WIZ][k]};
  const Vec3 wj = {col[C_WJX][k], col[C_WJY][k], col[C_WJZ][k]};
  c.wa = Lanes::select(ifirst, wi, wj);
  c.wb = Lanes::select(ifirst, wj, wi);

  const Coeffs p = {col[C_KN][k],   col[C_KS][k],   col[C_INV_KS][k], col[C_GN][k],
                    col[C_GS][k],   col[C_MU_S][k], col[C_BETA][k],   col[C_COH][k],
                    col[C_MU_R][k], col[C_MU_T][k], col[C_ROLL][k],   col[C_LEVER][k],
                    col[C_RESET][k]};
  Springs h = {
      {col[C_HIST + H_SLIDE][k], col[C_HIST + H_SLIDE + 1][k], col[C_HIST + H_SLIDE + 2][k]},
      {col[C_HIST + H_ROLL][k], col[C_HIST + H_ROLL + 1][k], col[C_HIST + H_ROLL + 2][k]},
      col[C_HIST + H_TWIST][k],
      {col[C_HIST + H_NORMAL][k], col[C_HIST + H_NORMAL + 1][k], col[C_HIST + H_NORMAL + 2][k]}};

  Geometry g;
  Lanes::LaneResult r;
  Lanes::evaluate_contact<ROLLING != 0, COHESIVE != 0, ADVANCE, DETAIL, EXACT != 0>(p, c, dt, h, g,
                                                                                    r);

  col[C_HIST + H_SLIDE][k] = h.slide.x;
  col[C_HIST + H_SLIDE + 1][k] = h.slide.y;
  col[C_HIST + H_SLIDE + 2][k] = h.slide.z;
  if (ROLLING) {
    col[C_HIST + H_ROLL][k] = h.roll.x;
    col[C_HIST + H_ROLL + 1][k] = h.roll.y;
    col[C_HIST + H_ROLL + 2][k] = h.roll.z;
    col[C_HIST + H_TWIST][k] = h.twist;
  }
  col[C_HIST + H_NORMAL][k] = h.normal.x;
  col[C_HIST + H_NORMAL + 1][k] = h.normal.y;
  col[C_HIST + H_NORMAL + 2][k] = h.normal.z;

  // back to the orientation (i, j)
  const Vec3 fi = sg * r.f;
  const Vec3 ti = Lanes::select(ifirst, r.ta, r.tb);
  const Vec3 tj = Lanes::select(ifirst, r.tb, r.ta);
  col[C_FX][k] = fi.x;
  col[C_FY][k] = fi.y;
  col[C_FZ][k] = fi.z;
  col[C_TIX][k] = ti.x;
  col[C_TIY][k] = ti.y;
  col[C_TIZ][k] = ti.z;
  col[C_TJX][k] = tj.x;
  col[C_TJY][k] = tj.y;
  col[C_TJZ][k] = tj.z;
  col[C_DELTA][k] = g.delta;
  if (!EXACT) col[C_RARE][k] = r.rare;

  if (DETAIL) {
    col[C_ENERGY][k] = r.energy;
    col[C_NX][k] = g.n.x;
    col[C_NY][k] = g.n.y;
    col[C_NZ][k] = g.n.z;
    col[C_LA][k] = g.la;
    col[C_FN][k] = r.fn;
    col[C_FN_TOTAL][k] = r.fn_total;
    col[C_FTX][k] = r.ft.x;
    col[C_FTY][k] = r.ft.y;
    col[C_FTZ][k] = r.ft.z;
    col[C_MRX][k] = r.mr.x;
    col[C_MRY][k] = r.mr.y;
    col[C_MRZ][k] = r.mr.z;
    col[C_MTX][k] = r.mt.x;
    col[C_MTY][k] = r.mt.y;
    col[C_MTZ][k] = r.mt.z;
    col[C_AREA][k] = r.area;
    col[C_FLAGS][k] =
        (r.slide ? CAP_SLIDE : 0) + (r.roll ? CAP_ROLL : 0) + (r.twist ? CAP_TWIST : 0);
  }
  return fi.x + fi.y + fi.z + ti.x + ti.y + ti.z;
}
}    // namespace

/* ----------------------------------------------------------------------
   evaluate the contact laws over a batch, one SIMD lane per contact (see KernelMode). Returns
   the sum of all forces and torques (finite unless a contact blew up).
------------------------------------------------------------------------- */

template <int ISA, int ROLLING, int COHESIVE, int MODE, int EXACT>
double PairRubble::evaluate_batch(ContactBatch *b, int nb, double dt)
{
  double (*__restrict col)[BATCH] = b->col;
  double check = 0.0;
#pragma omp simd reduction(+ : check)
  for (int k = 0; k < nb; ++k) check += evaluate_lane<ROLLING, COHESIVE, MODE, EXACT>(col, k, dt);
  return check;
}

/* ----------------------------------------------------------------------
   the kernel for this scene: rolling/cohesion compiled in only where some type pair has them
------------------------------------------------------------------------- */

template <int ISA> PairRubble::BatchKernel PairRubble::select_kernel(int mode, bool exact) const
{
  // (SETUP does not advance the springs, so it never needs the exact kernel)
  static const BatchKernel fast[3][3] = {{&PairRubble::evaluate_batch<ISA, 0, 0, STEP, 0>,
                                          &PairRubble::evaluate_batch<ISA, 0, 0, DETAILED, 0>,
                                          &PairRubble::evaluate_batch<ISA, 0, 0, SETUP, 0>},
                                         {&PairRubble::evaluate_batch<ISA, 1, 0, STEP, 0>,
                                          &PairRubble::evaluate_batch<ISA, 1, 0, DETAILED, 0>,
                                          &PairRubble::evaluate_batch<ISA, 1, 0, SETUP, 0>},
                                         {&PairRubble::evaluate_batch<ISA, 1, 1, STEP, 0>,
                                          &PairRubble::evaluate_batch<ISA, 1, 1, DETAILED, 0>,
                                          &PairRubble::evaluate_batch<ISA, 1, 1, SETUP, 0>}};
  static const BatchKernel full[3][2] = {{&PairRubble::evaluate_batch<ISA, 0, 0, STEP, 1>,
                                          &PairRubble::evaluate_batch<ISA, 0, 0, DETAILED, 1>},
                                         {&PairRubble::evaluate_batch<ISA, 1, 0, STEP, 1>,
                                          &PairRubble::evaluate_batch<ISA, 1, 0, DETAILED, 1>},
                                         {&PairRubble::evaluate_batch<ISA, 1, 1, STEP, 1>,
                                          &PairRubble::evaluate_batch<ISA, 1, 1, DETAILED, 1>}};
  const int kind = any_cohesive ? 2 : (any_rolling ? 1 : 0);
  if (!exact) return fast[kind][mode];
  return mode == SETUP ? nullptr : full[kind][mode];
}

/* ----------------------------------------------------------------------
   the batched contact loop, compiled once for each combination of energy/virial tally and contact
   recording, so that steps without output carry neither branch nor the recorded quantities.
   The neighbour list is walked in batches of up to BATCH touching pairs: gather, evaluate,
   scatter. Forces are added in neighbour-list order, as a plain loop would add them.
------------------------------------------------------------------------- */

template <int ISA, int EVFLAG, int RECORD>
void PairRubble::batch_loop(bool advance, bool apply, RunChecks &rc)
{
  const int nall = atom->nlocal + atom->nghost;
  if (nall == 0 || list->inum == 0) return;
  // LAMMPS stores per-atom 3-vectors contiguously: index the flat arrays directly
  const double *const xf = atom->x[0];
  const double *const vf = atom->v[0];
  const double *const wf = atom->omega[0];
  double *const ff = atom->f[0];
  double *const tf = atom->torque[0];
  const double *radius = atom->radius;
  const double *rmass = atom->rmass;
  const int *type = atom->type;
  const tagint *tag = atom->tag;
  const int nlocal = atom->nlocal;
  const int ntp = atom->ntypes + 1;
  const double dt = update->dt;
  const bool eflag_any = eflag_either != 0;

  const int inum = list->inum;
  const int *ilist = list->ilist;
  const int *numneigh = list->numneigh;
  int **firstneigh = list->firstneigh;

  const int mode = !advance ? SETUP : ((RECORD || (EVFLAG && eflag_any)) ? DETAILED : STEP);
  const BatchKernel kernel = select_kernel<ISA>(mode, false);
  const BatchKernel exact_kernel = select_kernel<ISA>(mode, true);
  double (*col)[BATCH] = batch->col;
  int *bi = batch->i, *bj = batch->j, *be = batch->e;
  // The working history of the history fix, as local pointers: the byte stores into the touch
  // flags may alias anything, and would otherwise make the compiler reload every member.
  double *const hist = fix_history->working_history();
  unsigned char *const touch = fix_history->working_touch();
  const int *const offset = fix_history->working_offset();
  const unsigned char *const orient = fix_history->working_orient();
  constexpr unsigned char FIRST = FixRubbleHistory::ORIENT_FIRST;
  constexpr unsigned char SELF = FixRubbleHistory::ORIENT_SELF;
  const Coeffs *const ctab = coeffs;
  const bool gather_coeffs = !coeffs_uniform;
  double erased = 0.0;
  double check = 0.0;

  int ii = 0, jj = 0;
  while (ii < inum) {
    // ---- find the next touching pairs. Whether a pair touches is close to a coin toss in a
    // dense packing, so it does not steer a branch: each pair is written into the next slot,
    // which is kept (nb advances) only if the pair touches. Only a contact that begins or ends
    // branches (not touching: end a contact that existed).
    int nb = 0;
    while (ii < inum) {
      const int i = ilist[ii];
      const double xi = xf[3 * i], yi = xf[3 * i + 1], zi = xf[3 * i + 2];
      const double ri = radius[i];
      const int *jlist = firstneigh[i];
      const int jnum = numneigh[i];
      const int e0 = offset[ii];
      for (; jj < jnum && nb < BATCH; ++jj) {
        const int j = jlist[jj] & NEIGHMASK;
        const double delx = xi - xf[3 * j];
        const double dely = yi - xf[3 * j + 1];
        const double delz = zi - xf[3 * j + 2];
        const double rsq = delx * delx + dely * dely + delz * delz;
        const double rj = radius[j];
        const double radsum = ri + rj;
        const int e = e0 + jj;
        const bool touching = rsq < radsum * radsum;
        if (touching != (touch[e] != 0))
          touch_changed(touching, touch[e], hist + (bigint) e * NHIST,
                        counted_here(j, nlocal, orient[e] & FIRST), params[type[i]][type[j]], ri,
                        rj, erased);
        const int k = nb;
        col[C_DX][k] = delx;
        col[C_DY][k] = dely;
        col[C_DZ][k] = delz;
        col[C_RSQ][k] = rsq;
        col[C_RI][k] = ri;
        col[C_RJ][k] = rj;
        bi[k] = i;
        bj[k] = j;
        be[k] = e;
        nb += touching;
      }
      if (jj < jnum) break;    // the batch is full inside this atom's neighbours
      ++ii;
      jj = 0;
    }
    if (nb == 0) break;

    // ---- gather the rest of what the laws read, for the touching pairs only
    for (int k = 0; k < nb; ++k) {
      if (k + PREFETCH < nb) {
        // the springs and the partner's velocity, spin, force and torque of a contact a few
        // ahead: the springs are read in ascending but irregular order, which the hardware
        // prefetcher misses
        const double *hp = hist + (bigint) be[k + PREFETCH] * NHIST;
        prefetch(hp);
        prefetch(hp + NHIST - 1);
        const int jp = bj[k + PREFETCH];
        prefetch(vf + 3 * jp);
        prefetch(wf + 3 * jp);
        prefetch(ff + 3 * jp, true);
        prefetch(tf + 3 * jp, true);
      }
      const int i = bi[k];
      const int j = bj[k];
      const unsigned char o = orient[be[k]];
      if (o & SELF) touches_own_image(tag[i]);
      col[C_MI][k] = rmass[i];
      col[C_MJ][k] = rmass[j];
      col[C_DVX][k] = vf[3 * j] - vf[3 * i];
      col[C_DVY][k] = vf[3 * j + 1] - vf[3 * i + 1];
      col[C_DVZ][k] = vf[3 * j + 2] - vf[3 * i + 2];
      col[C_WIX][k] = wf[3 * i];
      col[C_WIY][k] = wf[3 * i + 1];
      col[C_WIZ][k] = wf[3 * i + 2];
      col[C_WJX][k] = wf[3 * j];
      col[C_WJY][k] = wf[3 * j + 1];
      col[C_WJZ][k] = wf[3 * j + 2];
      col[C_SIGN][k] = (o & FIRST) ? 1.0 : -1.0;
      if (gather_coeffs) {
        const double *c = &ctab[type[i] * ntp + type[j]].kn;
        for (int s = 0; s < C_NGATHER - C_KN; ++s) col[C_KN + s][k] = c[s];
      }
    }

    gather_springs(hist, be, nb, col[C_HIST], BATCH);

    // ---- evaluate; a partly filled batch is padded with copies of its last contact, so that
    // every contact runs through the same vector code (no scalar remainder loop)
    const int nbpad = (nb + 7) & ~7;
    for (int c = 0; c < C_NGATHER; ++c)
      for (int k = nb; k < nbpad; ++k) col[c][k] = col[c][nb - 1];
    check += (this->*kernel)(batch, nbpad, dt);

    // ---- the few contacts the fast kernel flagged (a contact turned by more than ~3 mrad in
    // the step, a history without a stored normal) are evaluated again by the exact kernel, from
    // the springs as stored (the working copy is written only in the scatter below)
    double nrare = 0.0;
    for (int k = 0; k < nb; ++k) nrare += col[C_RARE][k];
    if (nrare > 0.0 && exact_kernel) {
      if (!rare_batch) rare_batch = new ContactBatch();
      double (*rc)[BATCH] = rare_batch->col;
      int m = 0;
      for (int k = 0; k < nb; ++k) {
        if (col[C_RARE][k] == 0.0) continue;
        for (int c = 0; c < C_NGATHER; ++c) rc[c][m] = col[c][k];
        const double *h = hist + (bigint) be[k] * NHIST;
        for (int s = 0; s < NHIST; ++s) rc[C_HIST + s][m] = h[s];
        rare_batch->i[m++] = k;
      }
      const int mpad = (m + 7) & ~7;
      for (int c = 0; c < C_NGATHER; ++c)
        for (int q = m; q < mpad; ++q) rc[c][q] = rc[c][m - 1];
      check += (this->*exact_kernel)(rare_batch, mpad, dt);
      for (int q = 0; q < m; ++q) {
        const int k = rare_batch->i[q];
        for (int s = 0; s < NHIST; ++s) col[C_HIST + s][k] = rc[C_HIST + s][q];
        for (int c = C_NGATHER; c < NCOLUMN; ++c) col[c][k] = rc[c][q];
      }
    }

    // ---- scatter. The force and torque of i are summed in registers while the contacts of one
    // i follow each other (the same additions in the same order as into memory).
    int iacc = -1;
    double fi[3] = {0.0, 0.0, 0.0}, ti[3] = {0.0, 0.0, 0.0};
    for (int k = 0; k < nb; ++k) {
      const int i = bi[k];
      const int j = bj[k];
      const double fx = col[C_FX][k], fy = col[C_FY][k], fz = col[C_FZ][k];
      if (apply) {
        if (i != iacc) {
          if (iacc >= 0)
            for (int d = 0; d < 3; ++d) {
              ff[3 * iacc + d] = fi[d];
              tf[3 * iacc + d] = ti[d];
            }
          iacc = i;
          for (int d = 0; d < 3; ++d) {
            fi[d] = ff[3 * i + d];
            ti[d] = tf[3 * i + d];
          }
        }
        fi[0] += fx;
        fi[1] += fy;
        fi[2] += fz;
        ti[0] += col[C_TIX][k];
        ti[1] += col[C_TIY][k];
        ti[2] += col[C_TIZ][k];
        if (j < nlocal) {
          ff[3 * j] -= fx;
          ff[3 * j + 1] -= fy;
          ff[3 * j + 2] -= fz;
          tf[3 * j] += col[C_TJX][k];
          tf[3 * j + 1] += col[C_TJY][k];
          tf[3 * j + 2] += col[C_TJZ][k];
        }
      }

      // (with EVFLAG and RECORD 0 the tally, the record and what feeds them compile away)
      const ContactDone done = {i,
                                j,
                                counted_here(j, nlocal, col[C_SIGN][k] > 0.0),
                                col[C_DELTA][k],
                                MIN(col[C_RI][k], col[C_RJ][k]),
                                col[C_KN][k],
                                eflag_any ? col[C_ENERGY][k] : 0.0,
                                fx,
                                fy,
                                fz,
                                col[C_DX][k],
                                col[C_DY][k],
                                col[C_DZ][k]};
      contact_done(done, EVFLAG != 0, RECORD != 0, nlocal, rc, [&] {
        const double sg = col[C_SIGN][k];
        ContactOutput o;
        o.a = sg > 0.0 ? i : j;
        o.b = sg > 0.0 ? j : i;
        o.n = {col[C_NX][k], col[C_NY][k], col[C_NZ][k]};
        o.la = col[C_LA][k];
        o.delta = done.delta;
        o.fn = col[C_FN][k];
        o.fn_total = col[C_FN_TOTAL][k];
        o.ft = {col[C_FTX][k], col[C_FTY][k], col[C_FTZ][k]};
        o.mr = {col[C_MRX][k], col[C_MRY][k], col[C_MRZ][k]};
        o.mt = {col[C_MTX][k], col[C_MTY][k], col[C_MTZ][k]};
        o.area = col[C_AREA][k];
        o.flags = static_cast<int>(col[C_FLAGS][k]);
        o.f = {sg * fx, sg * fy, sg * fz};
        return o;
      });
    }
    if (iacc >= 0)
      for (int d = 0; d < 3; ++d) {
        ff[3 * iacc + d] = fi[d];
        tf[3 * iacc + d] = ti[d];
      }
    if (advance) scatter_springs(col[C_HIST], BATCH, be, nb, hist);
  }
  erased_local += erased;
  rc.note_sum(check);
}

/* ----------------------------------------------------------------------
   the batched loop for this step's tally and recording
------------------------------------------------------------------------- */

template <int ISA>
void PairRubble::compute_batched_isa(bool record, bool advance, bool apply, RunChecks &rc)
{
  if (evflag) {
    if (record)
      batch_loop<ISA, 1, 1>(advance, apply, rc);
    else
      batch_loop<ISA, 1, 0>(advance, apply, rc);
  } else {
    if (record)
      batch_loop<ISA, 0, 1>(advance, apply, rc);
    else
      batch_loop<ISA, 0, 0>(advance, apply, rc);
  }
}

#if RUBBLE_BATCH_ISA == 0
#if defined(RUBBLE_AVX512_BATCH)
// compiled in pair_rubble_batch_avx512.cpp, not here
extern template void PairRubble::compute_batched_isa<1>(bool, bool, bool, RunChecks &);

namespace {
// x86-64-v4's AVX-512 subsets, with their registers enabled by the OS (a CPU that hides them, as
// valgrind's does, runs the loop of this file)
bool cpu_has_avx512()
{
  static const bool yes = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
                          __builtin_cpu_supports("avx512cd") &&
                          __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl");
  return yes;
}
}    // namespace
#endif

void PairRubble::compute_batched(bool record, bool advance, bool apply, RunChecks &rc)
{
  if (!batch) batch = new ContactBatch();
  if (!coeffs_ready) prepare_coeffs();
#if defined(RUBBLE_AVX512_BATCH)
  if (cpu_has_avx512()) {
    compute_batched_isa<1>(record, advance, apply, rc);
    return;
  }
#endif
  compute_batched_isa<0>(record, advance, apply, rc);
}

/* ---------------------------------------------------------------------- */

void PairRubble::destroy_batches()
{
  delete batch;
  delete rare_batch;
  delete[] coeffs;
  batch = rare_batch = nullptr;
  coeffs = nullptr;
}
#else
template void PairRubble::compute_batched_isa<RUBBLE_BATCH_ISA>(bool, bool, bool, RunChecks &);
#endif
