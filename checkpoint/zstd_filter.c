/* HDF5 filter 32015 ("zstd") over libzstd: chunks are plain zstd frames; cd_values[0], if
 * given, is the compression level (a signed int, default 3). It must never crash on a
 * damaged chunk: anything that is not exactly one well-formed frame makes the callback
 * return 0, which HDF5 turns into a read error.
 *
 * Compiled with DRAGSIM_ZSTD_PLUGIN defined it also exports the two H5PL entry points, so
 * the same code is the dynamically loaded plugin (HDF5_PLUGIN_PATH). */
#include "checkpoint/zstd_filter.h"

#include <pthread.h>
#include <stdint.h>
#include <zstd.h>

#ifdef DRAGSIM_ZSTD_PLUGIN
#include <H5PLextern.h>
#endif

/* HDF5 1.10 chunks are at most 4 GiB - 1; a frame that claims more is damaged. */
#define DRAGSIM_ZSTD_MAX_CHUNK ((unsigned long long)UINT32_MAX)

/* One compression context per thread, made for its first chunk and freed when the thread
 * ends. ZSTD_compress makes and clears a context for every call: for a checkpoint of 15k
 * grains (some 25 chunks) that took about half of its 19 ms, in page faults and memset.
 * ZSTD_compressCCtx writes the same frame as ZSTD_compress (which calls it). */
static pthread_key_t cctx_key;
static pthread_once_t cctx_once = PTHREAD_ONCE_INIT;
static int cctx_key_made = 0;
static void free_cctx(void* cctx) { ZSTD_freeCCtx((ZSTD_CCtx*)cctx); }
static void make_cctx_key(void) { cctx_key_made = pthread_key_create(&cctx_key, free_cctx) == 0; }
#ifdef DRAGSIM_ZSTD_PLUGIN
/* A plugin can be unloaded (H5close) while other threads live on: the key goes with it, so
 * that no thread's exit calls free_cctx once it is unmapped (their contexts are then left
 * behind; this thread's is freed). */
__attribute__((destructor)) static void drop_cctx_key(void) {
  if (!cctx_key_made) return;
  ZSTD_freeCCtx((ZSTD_CCtx*)pthread_getspecific(cctx_key));
  pthread_setspecific(cctx_key, NULL);
  pthread_key_delete(cctx_key);
  cctx_key_made = 0;
}
#endif
static ZSTD_CCtx* thread_cctx(void) {
  if (pthread_once(&cctx_once, make_cctx_key) != 0 || !cctx_key_made) return NULL;
  ZSTD_CCtx* cctx = (ZSTD_CCtx*)pthread_getspecific(cctx_key);
  if (cctx == NULL) {
    cctx = ZSTD_createCCtx();
    if (cctx != NULL && pthread_setspecific(cctx_key, cctx) != 0) {
      ZSTD_freeCCtx(cctx);
      return NULL;
    }
  }
  return cctx;
}

static size_t zstd_compress_chunk(size_t cd_nelmts, const unsigned cd_values[], size_t nbytes,
                                  size_t* buf_size, void** buf) {
  int level = DRAGSIM_ZSTD_DEFAULT_LEVEL;
  if (cd_nelmts >= 1) level = (int)cd_values[0]; /* stored as unsigned, may be negative */
  if (level < ZSTD_minCLevel()) level = ZSTD_minCLevel();
  if (level > ZSTD_maxCLevel()) level = ZSTD_maxCLevel();

  const size_t bound = ZSTD_compressBound(nbytes);
  void* out = H5allocate_memory(bound, 0);
  if (out == NULL) return 0;
  ZSTD_CCtx* cctx = thread_cctx();
  const size_t written = cctx != NULL ? ZSTD_compressCCtx(cctx, out, bound, *buf, nbytes, level)
                                      : ZSTD_compress(out, bound, *buf, nbytes, level);
  if (ZSTD_isError(written)) {
    H5free_memory(out);
    return 0;
  }
  H5free_memory(*buf);
  *buf = out;
  *buf_size = bound;
  return written;
}

static size_t zstd_decompress_chunk(size_t nbytes, size_t* buf_size, void** buf) {
  /* Exactly one frame spanning the whole chunk, with its size in the header (ZSTD_compress
   * always writes it). Trailing bytes or a second frame mean damage. */
  if (ZSTD_findFrameCompressedSize(*buf, nbytes) != nbytes) return 0;
  const unsigned long long size = ZSTD_getFrameContentSize(*buf, nbytes);
  if (size == ZSTD_CONTENTSIZE_UNKNOWN || size == ZSTD_CONTENTSIZE_ERROR) return 0;
  if (size > DRAGSIM_ZSTD_MAX_CHUNK) return 0;

  /* HDF5 does not like zero-sized buffers; a zero-length frame still gets one byte. */
  void* out = H5allocate_memory(size > 0 ? (size_t)size : 1, 0);
  if (out == NULL) return 0;
  const size_t got = ZSTD_decompress(out, (size_t)size, *buf, nbytes);
  if (ZSTD_isError(got) || got != (size_t)size) {
    H5free_memory(out);
    return 0;
  }
  H5free_memory(*buf);
  *buf = out;
  *buf_size = size > 0 ? (size_t)size : 1;
  return got;
}

static size_t zstd_filter(unsigned int flags, size_t cd_nelmts, const unsigned int cd_values[],
                          size_t nbytes, size_t* buf_size, void** buf) {
  if (buf == NULL || *buf == NULL || buf_size == NULL) return 0;
  if (flags & H5Z_FLAG_REVERSE) return zstd_decompress_chunk(nbytes, buf_size, buf);
  return zstd_compress_chunk(cd_nelmts, cd_values, nbytes, buf_size, buf);
}

static const H5Z_class2_t kZstdFilterClass = {
    H5Z_CLASS_T_VERS,
    (H5Z_filter_t)DRAGSIM_ZSTD_FILTER_ID,
    1, /* encoder present */
    1, /* decoder present */
    "zstd",
    NULL, /* can_apply: any type */
    NULL, /* set_local: the level comes from the caller */
    zstd_filter,
};

const H5Z_class2_t* dragsim_zstd_filter_class(void) { return &kZstdFilterClass; }

#ifdef DRAGSIM_ZSTD_PLUGIN
H5PL_type_t H5PLget_plugin_type(void) { return H5PL_TYPE_FILTER; }
const void* H5PLget_plugin_info(void) { return &kZstdFilterClass; }
#endif
