// Force-included (CMakeLists.txt) into every translation unit when the compiler is GCC 12 or
// older. Those versions' own intrinsic headers write their "undefined" vectors as
// `__m512d __Y = __Y;` (_mm512_undefined_pd and its siblings, which Eigen's AVX and AVX-512
// packet code reaches through casts and inserts). After inlining, -Wmaybe-uninitialized
// reports that line in the caller's translation unit, hundreds of times per file under
// -march=x86-64-v4, although the value is never read (GCC bug 105593, fixed in GCC 13);
// where the value provably reaches an instruction (Eigen's vectorized log and max), it is
// -Wuninitialized instead.
//
// Including <immintrin.h> here, first and between these pragmas, marks exactly those header
// lines as exempt. The warning stays on for every line of the project's own code and of
// every other header.
#pragma once
#if defined(__x86_64__) || defined(__i386__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#include <immintrin.h>
#pragma GCC diagnostic pop
#endif
