/* ----------------------------------------------------------------------
   USER-RUBBLE: the batched contact loop of pair_rubble_batch.cpp compiled a second time, for
   x86-64-v4 (AVX-512: eight contacts per vector and 32 vector registers). CMakeLists.txt
   compiles this file with -march=x86-64-v4 and defines RUBBLE_AVX512_BATCH where the plugin is
   built for x86-64-v3 and the compiler knows x86-64-v4; without that definition the file is
   empty. PairRubble::compute_batched runs this loop where the CPU has AVX-512 and the other one
   elsewhere. Per contact the two loops do the same arithmetic in the same order (one lane per
   contact either way), so their forces, torques and springs are the same to the bit.
------------------------------------------------------------------------- */

#if defined(RUBBLE_AVX512_BATCH)
#define RUBBLE_BATCH_ISA 1
#include "pair_rubble_batch.cpp"
#endif
