/* Loaded with LD_PRELOAD by test_cli: sets flush-to-zero and denormals-are-zero before
 * dragsim's main, as a library built with -ffast-math would, and at exit writes to
 * $DRAGSIM_FTZ_REPORT whether they are still set, one line per process ("dragsim clear"). dragsim must clear them (ARCHITECTURE.md P4). */
#define _GNU_SOURCE
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <xmmintrin.h>

static const unsigned kFlushToZeroAndDenormalsAreZero = (1u << 15) | (1u << 6);

static void report(void) {
  const char* path = getenv("DRAGSIM_FTZ_REPORT");
  FILE* f = path ? fopen(path, "a") : NULL;  /* every process of the command line reports */
  if (!f) return;
  fprintf(f, "%s %s\n", program_invocation_short_name,
          (_mm_getcsr() & kFlushToZeroAndDenormalsAreZero) ? "set" : "clear");
  fclose(f);
}

__attribute__((constructor)) static void set_flush_to_zero(void) {
  _mm_setcsr(_mm_getcsr() | kFlushToZeroAndDenormalsAreZero);
  atexit(report);
}
