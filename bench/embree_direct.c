/* Embree 4 without a Python wrapper: the same build and single-ray loop as embree_compare.py
 * runs through embreex, in C, so that the wrapper's per-ray cost (numpy indexing, Python
 * objects) is not charged to Embree. bench/embree_compare.py compiles it against the
 * libembree4 that embreex ships (no Embree headers needed: the few entry points used are
 * declared here from Embree 4's documented API) and runs it on each dump folder.
 *
 *   embree_direct DIR REPS [DEVICE_CONFIG]     e.g. DEVICE_CONFIG "threads=1"
 *
 * Reads DIR/vertices.f32, indices.u32, rays.f32 and hit_t.f32 (ivray's hits, to compare the
 * masks); prints `key value` lines: median build (rtcCommitScene) time, median single-thread
 * and all-thread trace times (rays handed out in chunks of 1024 by an atomic counter), the
 * resident-set growth of one build, hits and agreement with ivray. Kinds of rays and calls
 * (key prefixes): camera rays through rtcIntersect1 (no prefix), rtcIntersect8 (`packet8_`)
 * and rtcIntersect16 (`packet16_`) on 8 or 16 consecutive rays (rows of a 16x16 tile); when
 * DIR has trace_dump's shadow.f32, shadow rays through rtcOccluded1 (`shadow1_`),
 * rtcOccluded8 (`shadow8_`) and rtcOccluded16 (`shadow16_`); with random.f32, incoherent rays
 * through rtcIntersect1 (`random_`).
 */
#define _GNU_SOURCE
#include <malloc.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

typedef void *RTCDevice;
typedef void *RTCScene;
typedef void *RTCGeometry;

/* Enumerators as Embree 4's rtcore_common.h / rtcore_buffer.h / rtcore_geometry.h define them. */
enum { GEOMETRY_TYPE_TRIANGLE = 0 };
enum { BUFFER_TYPE_INDEX = 0, BUFFER_TYPE_VERTEX = 1 };
enum { FORMAT_UINT3 = 0x5003, FORMAT_FLOAT3 = 0x9003 };
#define INVALID_ID 0xFFFFFFFFu

/* RTCRayHit: RTCRay (48 bytes) then RTCHit; the hit part is padded past what any Embree 4
 * release writes (instID and instPrimID arrays), so the exact minor version does not matter. */
struct ray_hit {
  float org_x, org_y, org_z, tnear;
  float dir_x, dir_y, dir_z, time;
  float tfar;
  unsigned mask, id, flags;
  float ng_x, ng_y, ng_z, u, v;
  unsigned prim_id, geom_id;
  unsigned inst[9];
} __attribute__((aligned(16)));

RTCDevice rtcNewDevice(const char *config);
int rtcGetDeviceError(RTCDevice device);
RTCScene rtcNewScene(RTCDevice device);
void rtcReleaseScene(RTCScene scene);
void rtcCommitScene(RTCScene scene);
RTCGeometry rtcNewGeometry(RTCDevice device, int type);
void *rtcSetNewGeometryBuffer(RTCGeometry geometry, int type, unsigned slot, int format,
                              size_t byte_stride, size_t item_count);
void rtcCommitGeometry(RTCGeometry geometry);
unsigned rtcAttachGeometry(RTCScene scene, RTCGeometry geometry);
void rtcReleaseGeometry(RTCGeometry geometry);
void rtcIntersect1(RTCScene scene, struct ray_hit *ray_hit, void *args);

/* RTCRayN / RTCHitN / RTCRayHitN: the same fields as structures of arrays, aligned to the
 * packet's vector width; the hit part is padded as above. */
#define RAY_N(N)                                                                           \
  struct {                                                                                 \
    float org_x[N], org_y[N], org_z[N], tnear[N];                                          \
    float dir_x[N], dir_y[N], dir_z[N], time[N];                                           \
    float tfar[N];                                                                         \
    unsigned mask[N], id[N], flags[N];                                                     \
  }
#define HIT_N(N)                                                                           \
  struct {                                                                                 \
    float ng_x[N], ng_y[N], ng_z[N], u[N], v[N];                                           \
    unsigned prim_id[N], geom_id[N];                                                       \
    unsigned inst[9][N];                                                                   \
  }
struct ray_hit8 {
  RAY_N(8) ray;
  HIT_N(8) hit;
} __attribute__((aligned(32)));
struct ray_hit16 {
  RAY_N(16) ray;
  HIT_N(16) hit;
} __attribute__((aligned(64)));
struct ray1 {
  float org_x, org_y, org_z, tnear;
  float dir_x, dir_y, dir_z, time;
  float tfar;
  unsigned mask, id, flags;
} __attribute__((aligned(16)));
struct ray8 {
  RAY_N(8) r;
} __attribute__((aligned(32)));
struct ray16 {
  RAY_N(16) r;
} __attribute__((aligned(64)));

void rtcIntersect8(const int *valid, RTCScene scene, struct ray_hit8 *ray_hit, void *args);
void rtcIntersect16(const int *valid, RTCScene scene, struct ray_hit16 *ray_hit, void *args);
void rtcOccluded1(RTCScene scene, struct ray1 *ray, void *args);
void rtcOccluded8(const int *valid, RTCScene scene, struct ray8 *ray, void *args);
void rtcOccluded16(const int *valid, RTCScene scene, struct ray16 *ray, void *args);

static void *read_all(const char *dir, const char *name, size_t *bytes) {
  char path[4096];
  snprintf(path, sizeof path, "%s/%s", dir, name);
  FILE *f = fopen(path, "rb");
  if (!f) {
    fprintf(stderr, "cannot open %s\n", path);
    exit(1);
  }
  fseek(f, 0, SEEK_END);
  long n = ftell(f);
  fseek(f, 0, SEEK_SET);
  void *p = malloc(n > 0 ? (size_t)n : 1);
  if (!p || fread(p, 1, (size_t)n, f) != (size_t)n) {
    fprintf(stderr, "cannot read %s\n", path);
    exit(1);
  }
  fclose(f);
  *bytes = (size_t)n;
  return p;
}

static double now(clockid_t c) {
  struct timespec t;
  clock_gettime(c, &t);
  return t.tv_sec + t.tv_nsec * 1e-9;
}

static int cmp(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

static double median(double *v, int n) {
  qsort(v, n, sizeof *v, cmp);
  return v[n / 2];
}

static long status_bytes(const char *field) {
  FILE *f = fopen("/proc/self/status", "r");
  char line[256];
  long kib = -1;
  size_t len = strlen(field);
  while (f && fgets(line, sizeof line, f))
    if (strncmp(line, field, len) == 0) kib = atol(line + len);
  if (f) fclose(f);
  return kib * 1024;
}

static int reset_peak(void) {
  malloc_trim(0);
  FILE *f = fopen("/proc/self/clear_refs", "w");
  if (!f) return 0;
  int ok = fputs("5", f) >= 0;
  return fclose(f) == 0 && ok;
}

static const float *verts;
static const unsigned *tris;
static size_t nv, nt;

static RTCScene build(RTCDevice dev, double *build_s) {
  RTCScene scene = rtcNewScene(dev);
  RTCGeometry g = rtcNewGeometry(dev, GEOMETRY_TYPE_TRIANGLE);
  /* 16-byte vertex stride: Embree may read 16 bytes at the last vertex. */
  float *vb = rtcSetNewGeometryBuffer(g, BUFFER_TYPE_VERTEX, 0, FORMAT_FLOAT3, 16, nv);
  unsigned *ib = rtcSetNewGeometryBuffer(g, BUFFER_TYPE_INDEX, 0, FORMAT_UINT3, 12, nt);
  if (!vb || !ib) {
    fprintf(stderr, "Embree buffer allocation failed (error %d)\n", rtcGetDeviceError(dev));
    exit(1);
  }
  for (size_t k = 0; k < nv; k++) {
    memcpy(vb + 4 * k, verts + 3 * k, 12);
    vb[4 * k + 3] = 0;
  }
  memcpy(ib, tris, 12 * nt);
  rtcCommitGeometry(g);
  rtcAttachGeometry(scene, g);
  rtcReleaseGeometry(g);
  double t0 = now(CLOCK_MONOTONIC);
  rtcCommitScene(scene);
  *build_s = now(CLOCK_MONOTONIC) - t0;
  if (rtcGetDeviceError(dev) != 0) {
    fprintf(stderr, "Embree build failed (error %d)\n", rtcGetDeviceError(dev));
    exit(1);
  }
  return scene;
}

static const float *rays;
static size_t nr;
static float *out_t;
static unsigned *out_prim;
static RTCScene the_scene;
static atomic_size_t next_chunk;

/* The rays of the kind being traced (camera, shadow or random), their t range and where the
 * answers go: out_t (+inf on a miss, -inf when occluded) and out_prim. */
static const float *cur_rays;
static size_t cur_n;
static float cur_tnear, cur_tfar;

static inline void trace_one(size_t k) {
  const float *r = cur_rays + 6 * k;
  struct ray_hit rh;
  rh.org_x = r[0], rh.org_y = r[1], rh.org_z = r[2], rh.tnear = cur_tnear;
  rh.dir_x = r[3], rh.dir_y = r[4], rh.dir_z = r[5], rh.time = 0;
  rh.tfar = cur_tfar;
  rh.mask = 0xFFFFFFFFu, rh.id = 0, rh.flags = 0;
  rh.geom_id = INVALID_ID, rh.prim_id = INVALID_ID;
  rtcIntersect1(the_scene, &rh, NULL);
  out_t[k] = rh.geom_id == INVALID_ID ? INFINITY : rh.tfar;
  out_prim[k] = rh.geom_id == INVALID_ID ? INVALID_ID : rh.prim_id;
}

/* Rays a..b (at most N) as one packet of N lanes, the missing lanes invalid. */
#define FILL_RAYS(R, N)                                                                    \
  for (int l = 0; l < N; l++) {                                                            \
    size_t k = a + (size_t)l < b ? a + (size_t)l : a;                                      \
    const float *r = cur_rays + 6 * k;                                                     \
    valid[l] = a + (size_t)l < b ? -1 : 0;                                                 \
    (R).org_x[l] = r[0], (R).org_y[l] = r[1], (R).org_z[l] = r[2];                         \
    (R).dir_x[l] = r[3], (R).dir_y[l] = r[4], (R).dir_z[l] = r[5];                         \
    (R).tnear[l] = cur_tnear, (R).tfar[l] = cur_tfar, (R).time[l] = 0;                     \
    (R).mask[l] = 0xFFFFFFFFu, (R).id[l] = 0, (R).flags[l] = 0;                            \
  }

static void trace_range_1(size_t a, size_t b) {
  for (size_t k = a; k < b; k++) trace_one(k);
}

static void trace_range_8(size_t a0, size_t b0) {
  for (size_t a = a0; a < b0; a += 8) {
    size_t b = a + 8 < b0 ? a + 8 : b0;
    struct ray_hit8 rh;
    int valid[8];
    FILL_RAYS(rh.ray, 8)
    for (int l = 0; l < 8; l++) rh.hit.geom_id[l] = INVALID_ID, rh.hit.prim_id[l] = INVALID_ID;
    rtcIntersect8(valid, the_scene, &rh, NULL);
    for (size_t k = a; k < b; k++) {
      int hit = rh.hit.geom_id[k - a] != INVALID_ID;
      out_t[k] = hit ? rh.ray.tfar[k - a] : INFINITY;
      out_prim[k] = hit ? rh.hit.prim_id[k - a] : INVALID_ID;
    }
  }
}

static void trace_range_16(size_t a0, size_t b0) {
  for (size_t a = a0; a < b0; a += 16) {
    size_t b = a + 16 < b0 ? a + 16 : b0;
    struct ray_hit16 rh;
    int valid[16];
    FILL_RAYS(rh.ray, 16)
    for (int l = 0; l < 16; l++) rh.hit.geom_id[l] = INVALID_ID, rh.hit.prim_id[l] = INVALID_ID;
    rtcIntersect16(valid, the_scene, &rh, NULL);
    for (size_t k = a; k < b; k++) {
      int hit = rh.hit.geom_id[k - a] != INVALID_ID;
      out_t[k] = hit ? rh.ray.tfar[k - a] : INFINITY;
      out_prim[k] = hit ? rh.hit.prim_id[k - a] : INVALID_ID;
    }
  }
}

static void occluded_range_1(size_t a, size_t b) {
  for (size_t k = a; k < b; k++) {
    const float *r = cur_rays + 6 * k;
    struct ray1 ray;
    ray.org_x = r[0], ray.org_y = r[1], ray.org_z = r[2], ray.tnear = cur_tnear;
    ray.dir_x = r[3], ray.dir_y = r[4], ray.dir_z = r[5], ray.time = 0;
    ray.tfar = cur_tfar, ray.mask = 0xFFFFFFFFu, ray.id = 0, ray.flags = 0;
    rtcOccluded1(the_scene, &ray, NULL);
    out_t[k] = ray.tfar; /* -inf when occluded */
  }
}

static void occluded_range_8(size_t a0, size_t b0) {
  for (size_t a = a0; a < b0; a += 8) {
    size_t b = a + 8 < b0 ? a + 8 : b0;
    struct ray8 ray;
    int valid[8];
    FILL_RAYS(ray.r, 8)
    rtcOccluded8(valid, the_scene, &ray, NULL);
    for (size_t k = a; k < b; k++) out_t[k] = ray.r.tfar[k - a];
  }
}

static void occluded_range_16(size_t a0, size_t b0) {
  for (size_t a = a0; a < b0; a += 16) {
    size_t b = a + 16 < b0 ? a + 16 : b0;
    struct ray16 ray;
    int valid[16];
    FILL_RAYS(ray.r, 16)
    rtcOccluded16(valid, the_scene, &ray, NULL);
    for (size_t k = a; k < b; k++) out_t[k] = ray.r.tfar[k - a];
  }
}

static void (*cur_range)(size_t, size_t);

static void *worker(void *arg) {
  (void)arg;
  for (;;) {
    size_t a = atomic_fetch_add(&next_chunk, 1024);
    if (a >= cur_n) break;
    size_t b = a + 1024 < cur_n ? a + 1024 : cur_n;
    cur_range(a, b);
  }
  return NULL;
}

/* Each timing covers at least this long, repeating the pass (as trace_dump does): a pass
 * over a sample's few thousand shadow rays takes about a millisecond. */
#define MIN_TIMING_S 0.02

/* One pass over the rays on `threads` pthreads (1024-ray chunks from an atomic counter). */
static void multi_pass(pthread_t *th, int threads) {
  atomic_store(&next_chunk, 0);
  for (int k = 0; k < threads; k++) pthread_create(&th[k], NULL, worker, NULL);
  for (int k = 0; k < threads; k++) pthread_join(th[k], NULL);
}

/* Times one kind: `reps` single-thread timings (wall and thread CPU) and `reps` on `threads`
 * pthreads, each of one pass or, when a pass is shorter than MIN_TIMING_S, of as many
 * passes as make it that long (counted from a first, discarded single-thread pass), or of
 * BENCH_PASSES passes where the environment sets it; prints
 * PREFIX trace1_s, trace1_cpu_s, traceN_s, per pass. The answers of the last single-thread
 * pass stay in out_t / out_prim. */
static void time_kind(const char *prefix, void (*range)(size_t, size_t), const float *rs, size_t n,
                      float tnear, float tfar, int reps, int threads) {
  cur_rays = rs, cur_n = n, cur_tnear = tnear, cur_tfar = tfar, cur_range = range;
  double *v = malloc(sizeof(double) * reps), *c = malloc(sizeof(double) * reps);
  pthread_t *th = malloc(sizeof(pthread_t) * threads);
  /* BENCH_PASSES fixes the count (as in trace_dump; 1 for counting instructions). */
  const char *fixed_env = getenv("BENCH_PASSES");
  int fixed = fixed_env ? atoi(fixed_env) : 0;
  int passes = fixed > 0 ? fixed : 1;
  for (int r = 0; r < reps;) {
    double c0 = now(CLOCK_THREAD_CPUTIME_ID), t0 = now(CLOCK_MONOTONIC);
    for (int p = 0; p < passes; p++) range(0, n);
    double wall = now(CLOCK_MONOTONIC) - t0, cpu = now(CLOCK_THREAD_CPUTIME_ID) - c0;
    if (fixed <= 0 && passes == 1 && r == 0 && wall < MIN_TIMING_S) {
      double k = ceil(MIN_TIMING_S / (wall > 1e-7 ? wall : 1e-7));
      passes = k > 10000 ? 10000 : (int)k;
      continue;
    }
    v[r] = wall / passes;
    c[r] = cpu / passes;
    r++;
  }
  printf("%strace1_s %.6f\n", prefix, median(v, reps));
  printf("%strace1_cpu_s %.6f\n", prefix, median(c, reps));
  for (int r = 0; r < reps; r++) {
    double t0 = now(CLOCK_MONOTONIC);
    for (int p = 0; p < passes; p++) multi_pass(th, threads);
    v[r] = (now(CLOCK_MONOTONIC) - t0) / passes;
  }
  printf("%straceN_s %.6f\n", prefix, median(v, reps));
  free(v), free(c), free(th);
}

/* Optional input: NULL (and *bytes = 0) when DIR lacks the file. */
static void *read_opt(const char *dir, const char *name, size_t *bytes) {
  char path[4096];
  snprintf(path, sizeof path, "%s/%s", dir, name);
  if (access(path, R_OK) != 0) {
    *bytes = 0;
    return NULL;
  }
  return read_all(dir, name, bytes);
}

int main(int argc, char **argv) {
  if (argc < 3) {
    fprintf(stderr, "usage: embree_direct DIR REPS [DEVICE_CONFIG]\n");
    return 2;
  }
  const char *dir = argv[1];
  int reps = atoi(argv[2]);
  if (reps < 1) reps = 1;
  size_t bv, bi, br, bt;
  verts = read_all(dir, "vertices.f32", &bv);
  tris = read_all(dir, "indices.u32", &bi);
  rays = read_all(dir, "rays.f32", &br);
  const float *iv_t = read_all(dir, "hit_t.f32", &bt);
  nv = bv / 12, nt = bi / 12, nr = br / 24;
  if (bt / 4 != nr) {
    fprintf(stderr, "hit_t.f32 does not have one entry per ray\n");
    return 1;
  }
  for (size_t k = 0; k < 3 * nt; k++)
    if (tris[k] >= nv) {
      fprintf(stderr, "index %zu out of range\n", k);
      return 1;
    }
  out_t = malloc(4 * nr);
  out_prim = malloc(4 * nr);
  int threads = (int)sysconf(_SC_NPROCESSORS_ONLN);
  cpu_set_t set;
  if (sched_getaffinity(0, sizeof set, &set) == 0) threads = CPU_COUNT(&set);

  RTCDevice dev = rtcNewDevice(argc > 3 ? argv[3] : NULL);
  if (!dev) {
    fprintf(stderr, "rtcNewDevice failed\n");
    return 1;
  }
  double s;
  { /* Warm up the device and its thread pool on one triangle. */
    const float *v0 = verts;
    const unsigned *t0 = tris;
    size_t nv0 = nv, nt0 = nt;
    static const float tv[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    static const unsigned ti[3] = {0, 1, 2};
    verts = tv, tris = ti, nv = 3, nt = 1;
    rtcReleaseScene(build(dev, &s));
    verts = v0, tris = t0, nv = nv0, nt = nt0;
  }
  int have = reset_peak();
  long rss0 = status_bytes("VmRSS:"), anon0 = status_bytes("RssAnon:");
  the_scene = build(dev, &s);
  long hwm = status_bytes("VmHWM:"), anon1 = status_bytes("RssAnon:");
  if (have) printf("build_peak_rss_bytes %ld\n", hwm - rss0);
  printf("build_kept_rss_bytes %ld\n", anon1 - anon0);
  printf("buffer_bytes %zu\n", 16 * nv + 12 * nt);

  double *v = malloc(sizeof(double) * reps);
  for (int r = 0; r < reps; r++) {
    RTCScene sc = build(dev, &v[r]);
    rtcReleaseScene(sc);
  }
  printf("build_ms %.3f\n", median(v, reps) * 1e3);
  printf("threads %d\n", threads);

  /* Camera rays: rtcIntersect8 and 16 first, checked against rtcIntersect1's answers, which
   * stay in out_t / out_prim for the agreement with ivray. */
  float *t1 = malloc(4 * nr);
  time_kind("packet8_", trace_range_8, rays, nr, 0, INFINITY, reps, threads);
  memcpy(t1, out_t, 4 * nr);
  time_kind("packet16_", trace_range_16, rays, nr, 0, INFINITY, reps, threads);
  time_kind("", trace_range_1, rays, nr, 0, INFINITY, reps, threads);
  size_t hits = 0, disagree = 0, p8 = 0;
  double sum_t = 0;
  for (size_t k = 0; k < nr; k++) {
    int h = isfinite(out_t[k]);
    hits += h;
    if (h) sum_t += out_t[k];
    disagree += h != isfinite(iv_t[k]);
    p8 += isfinite(t1[k]) != h;
  }
  printf("hits %zu\nsum_t %.6f\nmask_disagree %zu\npacket8_mask_disagree %zu\n", hits, sum_t,
         disagree, p8);

  size_t bs, bsr, bsb;
  const float *shadow = read_opt(dir, "shadow.f32", &bs);
  const float *range = read_opt(dir, "shadow_range.f32", &bsr);
  const unsigned char *iv_blocked = read_opt(dir, "shadow_blocked.u8", &bsb);
  if (shadow && range && iv_blocked && bsr == 8 && bsb == bs / 24 && bs / 24 <= nr) {
    size_t ns = bs / 24;
    printf("shadow_rays %zu\n", ns);
    time_kind("shadow16_", occluded_range_16, shadow, ns, range[0], range[1], reps, threads);
    memcpy(t1, out_t, 4 * ns);
    time_kind("shadow8_", occluded_range_8, shadow, ns, range[0], range[1], reps, threads);
    time_kind("shadow1_", occluded_range_1, shadow, ns, range[0], range[1], reps, threads);
    size_t blocked = 0, d = 0, d16 = 0;
    for (size_t k = 0; k < ns; k++) {
      int b = out_t[k] == -INFINITY;
      blocked += b;
      d += b != (iv_blocked[k] != 0);
      d16 += b != (t1[k] == -INFINITY);
    }
    printf("shadow_blocked %zu\nshadow_disagree %zu\nshadow16_disagree %zu\n", blocked, d, d16);
  }
  size_t brd, brt;
  const float *random = read_opt(dir, "random.f32", &brd);
  const float *iv_rt = read_opt(dir, "random_hit_t.f32", &brt);
  if (random && iv_rt && brt == brd / 6 && brd / 24 <= nr) {
    size_t nrand = brd / 24;
    printf("random_rays %zu\n", nrand);
    time_kind("random_", trace_range_1, random, nrand, 0, INFINITY, reps, threads);
    size_t h = 0, d = 0;
    for (size_t k = 0; k < nrand; k++) {
      h += isfinite(out_t[k]);
      d += isfinite(out_t[k]) != isfinite(iv_rt[k]);
    }
    printf("random_hits %zu\nrandom_mask_disagree %zu\n", h, d);
  }
  printf("rays %zu\ntriangles %zu\n", nr, nt);
  return 0;
}
