/* One DQN update of many independent dueling networks (boxpush/learners/native.py), network by network.

boxpush_dqn_update, for each network g: the TD target of the newest stored step under g's target network
(if asked), the forward of g's minibatch (its observations read from the replay memory's rows in place),
the squared TD error, the backward written out, and Adam on g's parameters, all before the next network
is touched; meanwhile the next network's parameters and this one's Adam moments are fetched into cache.
One network's activations and gradients (~150 KB at Table 2's sizes) stay in L2 from the first product to
the Adam step; the PyTorch update (dqn_update.py) writes each of them for all networks at once and reads
them back, and memory traffic was most of its time (docs/benchmarks.md). boxpush_dueling_q: Q-values of
every network for its own rows (acting, stored targets). The arithmetic is the fused update's in another
order of float32 additions; tests/test_learners.py holds both to a per-agent PyTorch reference.

Written with GCC vector extensions of VW floats: VW = 16 (one AVX-512 register) where the compiler targets
AVX-512, else VW = 8 (one AVX2 register; two NEON registers on ARM64). A 64-byte vector type on a CPU
without AVX-512 is lowered by GCC largely to scalar code (docs/benchmarks.md), hence the width follows the
target. Every product sums over its inner index in the same
order whatever the width and tiling, so the products are meant to be bit-identical between the AVX2 and AVX-512 builds;
only Adam's square root and division differ (AVX-512: estimates refined by a Newton step, see adam()).
The two hidden widths must be multiples of 16 and the actions at most 15 (the heads [V | A] are padded to
HW = 1 + A rounded up to whole vectors, at most 16; the Python side checks); observation size and batch are
free.

Layouts (row-major, float32 unless said): parameters of network g at g * size in each of the eight
tensors (w1 [O, H1], b1 [H1], w2 [H1, H2], b2 [H2], wv [H2, 1], bv [1], wa [H2, A], ba [A]), Adam's two
moments likewise; observations: rows of `obs` (O floats each), row `rows[g * B + b]` is sample b of network
g; action (int64) and target [G, B], or targets read at target[cells[g * B + b]]. */

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#ifdef __AVX512F__
#include <immintrin.h>
#endif

/* -DBOXPUSH_PROFILE (benchmarks/update_profile.py --native): cycles of each part of the update, summed over
   networks and calls into boxpush_phase_cycles (x86 time-stamp counter). */
#ifdef BOXPUSH_PROFILE
#include <x86intrin.h>
double boxpush_phase_cycles[16];
#define PHASE_START unsigned long long phase_last_ = __rdtsc()
#define PHASE(i)                                                                                         \
    do {                                                                                                 \
        const unsigned long long now_ = __rdtsc();                                                       \
        boxpush_phase_cycles[i] += (double)(now_ - phase_last_);                                         \
        phase_last_ = now_;                                                                              \
    } while (0)
#else
#define PHASE_START ((void)0)
#define PHASE(i) ((void)0)
#endif

#ifdef __AVX512F__
#define VW 16 /* floats per vector */
#define MR 8  /* rows per register tile: 8 x 2 vectors = 16 accumulators of the 32 AVX-512 registers */
#else
#define VW 8
#define MR 6 /* 6 x 2 vectors = 12 accumulators, 2 rows of B and a broadcast: 15 of the 16 AVX2 registers */
#endif
#define NV 2 /* vectors per register tile's row */

/* the vector width this build was compiled for (native.py reports it) */
int boxpush_vector_width(void) { return VW; }

typedef float vf __attribute__((vector_size(4 * VW)));
typedef int32_t vi __attribute__((vector_size(4 * VW)));
typedef float vfu __attribute__((vector_size(4 * VW), aligned(4), may_alias)); /* unaligned access */

#define INLINE static inline __attribute__((always_inline))

INLINE vf ld(const float *p) { return *(const vfu *)p; }
INLINE void st(float *p, vf v) { *(vfu *)p = v; }
/* (not (vf){0} + x: that is a scalar add of 0, which IEEE does not let the compiler drop, before the broadcast) */
#if VW == 16
INLINE vf bc(float x) { return (vf){x, x, x, x, x, x, x, x, x, x, x, x, x, x, x, x}; }
#else
INLINE vf bc(float x) { return (vf){x, x, x, x, x, x, x, x}; }
#endif
INLINE vf keep_where_positive(vf x, vf gate) { return (vf)((vi)x & (gate > (vf){0})); }
/* ReLU that keeps NaN, as torch.relu does (x > 0 is false for NaN): a NaN must reach the loss, where the
   trainer's guard stops the run, not vanish into a dead unit */
INLINE vf relu_keep_nan(vf x) { return (vf)((vi)x & ((x > (vf){0}) | (x != x))); }

/* The bytes one network's update will touch next, fetched into cache one line per step of the products'
   inner loops (the hardware prefetcher does not see them coming: they are another network's). */
#define STREAM_MAX 128
typedef struct {
    const char *start[STREAM_MAX];
    long bytes[STREAM_MAX];
    int n, seg;
    long off;
} stream_t;

INLINE void stream_add(stream_t *s, const void *p, long bytes) {
    if (s->n < STREAM_MAX && bytes > 0) {
        s->start[s->n] = p;
        s->bytes[s->n++] = bytes;
    }
}

INLINE void stream_next(stream_t *s) {
    if (s->seg < s->n) {
        __builtin_prefetch(s->start[s->seg] + s->off, 1, 3);
        if ((s->off += 64) >= s->bytes[s->seg]) {
            s->seg++;
            s->off = 0;
        }
    }
}

/* One register tile of C [mr, VW nv] (+)= A [mr, K] B [K, VW nv]. A's element (i, k) is arow[i][k]
   (trans = 0) or arow[k][i] (trans = 1): A is only ever broadcast, so any layout serves, and the
   observations are read from the replay memory's rows in place. B's rows are contiguous (ldb apart).
   On store: + bias (a row, or NULL), then ReLU (relu) or the ReLU mask of `gate` (its rows ldg apart). */
INLINE void tile(const int mr, const int nv, int K, const float *const *arow, int a0, int trans,
                 const float *B, long ldb, float *C, long ldc, const float *bias, int relu,
                 const float *gate, long ldg, stream_t *pf) {
    vf acc[MR][NV];
#pragma GCC unroll 8
    for (int i = 0; i < mr; i++)
#pragma GCC unroll 2
        for (int v = 0; v < nv; v++) acc[i][v] = bias ? ld(bias + VW * v) : (vf){0};
    for (int k = 0; k < K; k++) {
        if (pf) stream_next(pf);
        vf b[NV];
#pragma GCC unroll 2
        for (int v = 0; v < nv; v++) b[v] = ld(B + k * ldb + VW * v);
#pragma GCC unroll 8
        for (int i = 0; i < mr; i++) {
            vf a = bc(trans ? arow[k][a0 + i] : arow[a0 + i][k]);
#pragma GCC unroll 2
            for (int v = 0; v < nv; v++) acc[i][v] += a * b[v];
        }
    }
#pragma GCC unroll 8
    for (int i = 0; i < mr; i++)
#pragma GCC unroll 2
        for (int v = 0; v < nv; v++) {
            vf x = acc[i][v];
            if (relu) x = relu_keep_nan(x);
            if (gate) x = keep_where_positive(x, ld(gate + i * ldg + VW * v));
            st(C + i * ldc + VW * v, x);
        }
}

/* C [M, N] = A [M, K] B [K, N] (+ bias, ReLU or gate as in tile); N a multiple of VW. */
static void gemm(int M, int N, int K, const float *const *arow, int trans, const float *B, long ldb,
                 float *C, long ldc, const float *bias, int relu, const float *gate, long ldg, stream_t *pf) {
    for (int j = 0; j < N; j += NV * VW) {
        const int wide = N - j >= NV * VW;
        const float *bj = B + j, *biasj = bias ? bias + j : NULL, *gj = gate ? gate + j : NULL;
        float *cj = C + j;
        int i = 0;
#define TILE(mr, nv) tile(mr, nv, K, arow, i, trans, bj, ldb, cj + i * ldc, ldc, biasj, relu, gj ? gj + i * ldg : NULL, ldg, pf)
#define ROWS(nv)                                                                                        \
    do {                                                                                                \
        for (; i + MR <= M; i += MR) TILE(MR, nv);                                                      \
        if (MR == 6) /* (AVX2: M = 32 is 5 x 6 + 2, M = 76 is 12 x 6 + 4) */                         \
            for (; i + 4 <= M; i += 4) TILE(4, nv);                                                     \
        for (; i + 2 <= M; i += 2) TILE(2, nv);                                                         \
        for (; i < M; i++) TILE(1, nv);                                                                 \
    } while (0)
        if (wide)
            ROWS(2);
        else
            ROWS(1); /* (N - j = VW: NV = 2 makes that the only narrower case) */
#undef ROWS
#undef TILE
    }
}

/* Column sums of X [M, N] into out [N] (N a multiple of VW): a bias's gradient. */
static void column_sums(int M, int N, const float *X, float *out) {
    for (int j = 0; j < N; j += VW) {
        vf s = {0};
        for (int i = 0; i < M; i++) s += ld(X + (long)i * N + j);
        st(out + j, s);
    }
}

/* out [N, M] = in [M, N] transposed, M and N multiples of VW: VW x VW blocks transposed in registers, in
   log2(VW) rounds of two-source shuffles that each swap one bit of the row index with the lane index (a
   scalar loop of strided stores cost 7 % of the update). */
static void transpose(int M, int N, const float *in, float *out) {
    for (int i0 = 0; i0 < M; i0 += VW)
        for (int j0 = 0; j0 < N; j0 += VW) {
            vf r[VW];
            for (int i = 0; i < VW; i++) r[i] = ld(in + (long)(i0 + i) * N + j0);
#define ROUND(h)                                                                                        \
    for (int i = 0; i < VW; i++)                                                                        \
        if (!(i & h)) {                                                                                 \
            const vi lo = {LANES(h, 0)}, hi = {LANES(h, 1)};                                            \
            const vf a = r[i], b = r[i + h];                                                            \
            r[i] = __builtin_shuffle(a, b, lo);                                                         \
            r[i + h] = __builtin_shuffle(a, b, hi);                                                     \
        }
/* lane c of the new row i (upper = 0) or i + h (upper = 1): from a's lane c or b's (index VW + c) */
#define L(h, u, c) ((c) & (h) ? VW + (c) - (u ? 0 : (h)) : (c) + (u ? (h) : 0))
#if VW == 16
#define LANES(h, u) L(h, u, 0), L(h, u, 1), L(h, u, 2), L(h, u, 3), L(h, u, 4), L(h, u, 5), L(h, u, 6), L(h, u, 7), \
                    L(h, u, 8), L(h, u, 9), L(h, u, 10), L(h, u, 11), L(h, u, 12), L(h, u, 13), L(h, u, 14), L(h, u, 15)
            ROUND(8) ROUND(4) ROUND(2) ROUND(1)
#else
#define LANES(h, u) L(h, u, 0), L(h, u, 1), L(h, u, 2), L(h, u, 3), L(h, u, 4), L(h, u, 5), L(h, u, 6), L(h, u, 7)
            ROUND(4) ROUND(2) ROUND(1)
#endif
#undef ROUND
#undef L
#undef LANES
            for (int j = 0; j < VW; j++) st(out + (long)(j0 + j) * M + i0, r[j]);
        }
}

typedef struct {
    float beta1, beta2, eps, step_size, bias_correction2_sqrt;
} adam_t;

/* torch.optim.Adam's step (no weight decay, no AMSGrad) on n values:
   m = lerp(m, g, 1 - beta1); v = beta2 v + (1 - beta2) g^2; p -= step_size m / (sqrt(v) / bc2 + eps).
   With AVX-512, sqrt(v) and the division come from the 14-bit reciprocal estimates refined by one Newton
   step (a few float32 ulps, against one for IEEE sqrt and division): there the exact ones cost more than
   half of the update's time beside the products. Values v below
   FLT_MIN (zero, or subnormal) count as 0: sqrt(v) / bc2 is then below 4e-18, which vanishes beside eps
   (torch's 1e-8) in float32 anyway. Elsewhere the exact formula, which the compiler vectorises (with AVX2
   the same estimates were slower than it: Adam waits on memory there, not on the divider). */
static void adam(long n, float *restrict p, float *restrict m, float *restrict v, const float *restrict g,
                 const adam_t *o) {
    const float b2 = o->beta2, one_b1 = 1.0f - o->beta1, one_b2 = 1.0f - o->beta2;
    const float step_size = o->step_size, inv_bc2 = 1.0f / o->bias_correction2_sqrt, eps = o->eps;
    long i = 0;
#ifdef __AVX512F__
    const __m512 c_one_b1 = _mm512_set1_ps(one_b1), c_b2 = _mm512_set1_ps(b2), c_one_b2 = _mm512_set1_ps(one_b2);
    const __m512 c_step = _mm512_set1_ps(step_size), c_inv_bc2 = _mm512_set1_ps(inv_bc2), c_eps = _mm512_set1_ps(eps);
    const __m512 half = _mm512_set1_ps(0.5f), three_halves = _mm512_set1_ps(1.5f), two = _mm512_set1_ps(2.0f);
    const __m512 tiny = _mm512_set1_ps(1.17549435e-38f);
    for (; i + 16 <= n; i += 16) {
        const __m512 gi = _mm512_loadu_ps(g + i), mo = _mm512_loadu_ps(m + i), vo = _mm512_loadu_ps(v + i);
        const __m512 mi = _mm512_fmadd_ps(c_one_b1, _mm512_sub_ps(gi, mo), mo);
        const __m512 vi = _mm512_fmadd_ps(c_b2, vo, _mm512_mul_ps(_mm512_mul_ps(c_one_b2, gi), gi));
        _mm512_storeu_ps(m + i, mi);
        _mm512_storeu_ps(v + i, vi);
        __m512 r = _mm512_rsqrt14_ps(vi); /* r = r (3/2 - v r^2 / 2) */
        r = _mm512_mul_ps(r, _mm512_fnmadd_ps(_mm512_mul_ps(half, vi), _mm512_mul_ps(r, r), three_halves));
        const __m512 root = _mm512_maskz_mul_ps(_mm512_cmp_ps_mask(vi, tiny, _CMP_GE_OQ), vi, r);
        const __m512 den = _mm512_fmadd_ps(root, c_inv_bc2, c_eps);
        __m512 q = _mm512_rcp14_ps(den); /* q = q (2 - den q) */
        q = _mm512_mul_ps(q, _mm512_fnmadd_ps(den, q, two));
        _mm512_storeu_ps(p + i, _mm512_fnmadd_ps(_mm512_mul_ps(c_step, mi), q, _mm512_loadu_ps(p + i)));
    }
#endif
    for (; i < n; i++) {
        const float gi = g[i];
        const float mi = m[i] + one_b1 * (gi - m[i]);
        const float vi = b2 * v[i] + one_b2 * gi * gi;
        m[i] = mi;
        v[i] = vi;
        p[i] -= step_size * mi / (sqrtf(vi) * inv_bc2 + eps);
    }
}

/* The heads' width: [V | A] padded to whole vectors, at most 16 (1 + A <= 16 is checked in Python): 8 columns
   for Table 2's 6 actions on AVX2, 16 on AVX-512 (there a constant, which the products specialise on). */
INLINE int heads_width(int A) { return VW == 16 ? 16 : (1 + A + VW - 1) / VW * VW; }

/* The heads [V | A] side by side, padded: wh [H2, HW] = [wv | wa | 0], bh [HW] = [bv | ba | 0] (the padding
   columns are left as they are: 0 in every scratch here). */
static void pack_heads(int H2, int A, int HW, const float *wv, const float *bv, const float *wa, const float *ba,
                       float *wh, float *bh) {
    for (int j = 0; j < H2; j++) {
        wh[(long)j * HW] = wv[j];
        for (int a = 0; a < A; a++) wh[(long)j * HW + 1 + a] = wa[(long)j * A + a];
    }
    bh[0] = bv[0];
    for (int a = 0; a < A; a++) bh[1 + a] = ba[a];
}

/* Q [M, A] = V + A - mean(A) of one network (its eight parameter tensors at p[0..7]) for the observations
   xrow[0..M-1]; h1, h2 [M, H1 | H2] with their row pointers, va [M, HW], wh [H2, HW] and bh [HW] (whose
   padding columns are 0) are scratch. */
static void q_rows(int M, int O, int H1, int H2, int A, const float *const *p, const float *const *xrow,
                   const float *const *h1row, const float *const *h2row, float *h1, float *h2, float *va,
                   float *wh, float *bh, float *q, stream_t *pf) {
    const int HW = heads_width(A);
    pack_heads(H2, A, HW, p[4], p[5], p[6], p[7], wh, bh);
    gemm(M, H1, O, xrow, 0, p[0], H1, h1, H1, p[1], 1, NULL, 0, pf);
    gemm(M, H2, H1, h1row, 0, p[2], H2, h2, H2, p[3], 1, NULL, 0, pf);
    gemm(M, HW, H2, h2row, 0, wh, HW, va, HW, bh, 0, NULL, 0, pf);
    for (int m = 0; m < M; m++) {
        const float *row = va + (long)m * HW;
        float mean = 0;
        for (int a = 0; a < A; a++) mean += row[1 + a];
        mean /= A;
        for (int a = 0; a < A; a++) q[(long)m * A + a] = row[0] + row[1 + a] - mean; /* as q_from_heads */
    }
}

/* The arguments of one update of networks [g_lo, g_hi) of G, by name (native.py's UpdateArgs: the same
   fields in the same order; boxpush_dqn_args_layout lets it check). Sizes: minibatch B, observation O,
   hidden H1 and H2, actions A (1 + A <= 16). params / exp_avg / exp_avg_sq: the eight tensors in the order
   w1 b1 w2 b2 wv bv wa ba; grad_out: eight tensors like them to receive the gradients, or NULLs. Sample b of
   network g: observation row rows[g * B + b] of obs, action action[g * B + b], TD target target[g * B + b],
   or target[cells[g * B + b]] when cells is given. tparams (target parameters, or NULLs), new_*: the newest
   stored step, whose TD target is written first; act_q [G, A] (or NULL): then, after Adam, the Q-values of
   that step's next observation. loss [G]: each network's mean squared TD error (before its step). */
typedef struct {
    int B, O, H1, H2, A;
    float *params[8], *exp_avg[8], *exp_avg_sq[8], *grad_out[8], *tparams[8];
    const float *obs;
    const int64_t *rows, *action;
    float *target;
    const int64_t *cells;
    const float *new_obs;
    const int64_t *new_row, *new_cell;
    const float *new_reward, *new_discount;
    float *act_q, *loss;
    float beta1, beta2, eps, step_size, bias_correction2_sqrt;
} boxpush_dqn_args;

/* The struct's size and the offset of its first float field, for native.py to check its copy against. */
void boxpush_dqn_args_layout(long out[2]) {
    out[0] = (long)sizeof(boxpush_dqn_args);
    out[1] = (long)offsetof(boxpush_dqn_args, beta1);
}

/* One network's activations, gradients and packed heads during its update. */
typedef struct {
    float *h1, *h2, *va, *dva, *dh2, *dh1, *w2_t, *wh, *wh_t, *dwh, *bh, *dbh, *grad[8];
} update_scratch;

/* The scratch arrays laid out from base, each on its own cache line (the heads' arrays sized for HW <= 16);
   returns the floats they take. Called with base = NULL for the size, then with the memory: the layout is
   written once. */
static long carve_update_scratch(update_scratch *s, float *base, int B, int H1, int H2, const long size[8]) {
    long used = 0;
#define TAKE(field, n) (s->field = base ? base + used : NULL, used += ((long)(n) + 15) / 16 * 16)
    TAKE(h1, B * H1);
    TAKE(h2, B * H2);
    TAKE(va, B * 16);
    TAKE(dva, B * 16);
    TAKE(dh2, B * H2);
    TAKE(dh1, B * H1);
    TAKE(w2_t, H2 * H1);
    TAKE(wh, H2 * 16);
    TAKE(wh_t, 16 * H2);
    TAKE(dwh, H2 * 16);
    TAKE(bh, 16);
    TAKE(dbh, 16);
    for (int t = 0; t < 8; t++) TAKE(grad[t], size[t]);
#undef TAKE
    return used;
}

/* Networks [g_lo, g_hi): one update each (see boxpush_dqn_args). Returns 0, or -1 if the scratch memory
   could not be allocated. */
int boxpush_dqn_update(int g_lo, int g_hi, const boxpush_dqn_args *args) {
    const int B = args->B, O = args->O, H1 = args->H1, H2 = args->H2, A = args->A;
    float *const *params = args->params, *const *exp_avg = args->exp_avg, *const *exp_avg_sq = args->exp_avg_sq;
    float *const *grad_out = args->grad_out, *const *tparams = args->tparams;
    const float *obs = args->obs, *new_obs = args->new_obs, *new_reward = args->new_reward;
    const float *new_discount = args->new_discount;
    const int64_t *rows = args->rows, *action = args->action, *cells = args->cells;
    const int64_t *new_row = args->new_row, *new_cell = args->new_cell;
    float *target = args->target, *act_q = args->act_q, *loss = args->loss;
    const int NH = 1 + A, HW = heads_width(A); /* the heads [V | A], padded to HW columns with zeros */
    const long size[8] = {(long)O * H1, H1, (long)H1 * H2, H2, H2, 1, (long)H2 * A, A};
    update_scratch sc;
    const long n_scratch = carve_update_scratch(&sc, NULL, B, H1, H2, size);
    float *scratch = aligned_alloc(64, n_scratch * sizeof(float)); /* (a multiple of 64 bytes) */
    const float **xrow = malloc(sizeof(float *) * B * 4);
    if (!scratch || !xrow) {
        free(scratch);
        free(xrow);
        return -1;
    }
    memset(scratch, 0, n_scratch * sizeof(float)); /* the heads' padding columns stay 0 */
    carve_update_scratch(&sc, scratch, B, H1, H2, size);
    const float **h1row = xrow + B, **h2row = xrow + 2 * B, **dvarow = xrow + 3 * B;
    float *h1 = sc.h1, *h2 = sc.h2, *va = sc.va, *dva = sc.dva, *dh2 = sc.dh2, *dh1 = sc.dh1, *w2_t = sc.w2_t;
    float *wh = sc.wh, *wh_t = sc.wh_t, *dwh = sc.dwh, *bh = sc.bh, *dbh = sc.dbh, *const *grad = sc.grad;
    const adam_t opt = {args->beta1, args->beta2, args->eps, args->step_size, args->bias_correction2_sqrt};
    for (int b = 0; b < B; b++) {
        h1row[b] = h1 + (long)b * H1;
        h2row[b] = h2 + (long)b * H2;
        dvarow[b] = dva + (long)b * HW;
    }

    PHASE_START;
    for (int g = g_lo; g < g_hi; g++) {
        const float *w1 = params[0] + g * size[0], *b1 = params[1] + g * size[1];
        const float *w2 = params[2] + g * size[2], *b2 = params[3] + g * size[3];
        const float *wv = params[4] + g * size[4], *bv = params[5] + g * size[5];
        const float *wa = params[6] + g * size[6], *ba = params[7] + g * size[7];
        const int64_t *act = action + (long)g * B;
        for (int b = 0; b < B; b++) xrow[b] = obs + rows[(long)g * B + b] * O;
        /* to fetch while this network computes: its Adam moments (used last), then the next network's
           parameters and observations (used first) */
        stream_t pf = {.n = 0, .seg = 0, .off = 0};
        for (int t = 0; t < 8; t++) {
            stream_add(&pf, exp_avg[t] + g * size[t], sizeof(float) * size[t]);
            stream_add(&pf, exp_avg_sq[t] + g * size[t], sizeof(float) * size[t]);
        }
        if (g + 1 < g_hi) {
            for (int t = 0; t < 8; t++) stream_add(&pf, params[t] + (g + 1) * size[t], sizeof(float) * size[t]);
            if (tparams[0]) {
                for (int t = 0; t < 8; t++) stream_add(&pf, tparams[t] + (g + 1) * size[t], sizeof(float) * size[t]);
                stream_add(&pf, new_obs + new_row[g + 1] * O, sizeof(float) * O);
            }
            for (int b = 0; b < B; b++) stream_add(&pf, obs + rows[(long)(g + 1) * B + b] * O, sizeof(float) * O);
        }

        if (tparams[0]) { /* the newest stored step's TD target under this network's target network, first:
                             its own minibatch may hold that step */
            const float *tp[8], *xnew[1] = {new_obs + new_row[g] * O};
            for (int t = 0; t < 8; t++) tp[t] = tparams[t] + g * size[t];
            float qn[16];
            q_rows(1, O, H1, H2, A, tp, xnew, h1row, h2row, h1, h2, va, wh, bh, qn, NULL);
            float best = qn[0];
            for (int a = 1; a < A; a++) best = qn[a] > best ? qn[a] : best;
            target[new_cell[g]] = new_reward[g] + new_discount[g] * best;
        }

        PHASE(0);
        /* forward: h1 = relu(x w1 + b1), h2 = relu(h1 w2 + b2), [V | A] = h2 [wv | wa] + [bv | ba] */
        gemm(B, H1, O, xrow, 0, w1, H1, h1, H1, b1, 1, NULL, 0, &pf);
        PHASE(1);
        gemm(B, H2, H1, h1row, 0, w2, H2, h2, H2, b2, 1, NULL, 0, &pf);
        PHASE(2);
        pack_heads(H2, A, HW, wv, bv, wa, ba, wh, bh);
        gemm(B, HW, H2, h2row, 0, wh, HW, va, HW, bh, 0, NULL, 0, NULL);

        /* loss: Q(s, a) = V + A_a - mean(A); delta = Q - y; dL/dQ = 2 delta / B; dV = dQ, dA_j = dQ ([j = a] - 1/A) */
        float sum_sq = 0;
        for (int b = 0; b < B; b++) {
            const float *row = va + (long)b * HW;
            float mean = 0;
            for (int a = 0; a < A; a++) mean += row[1 + a];
            mean /= A;
            const float y = cells ? target[cells[(long)g * B + b]] : target[(long)g * B + b];
            const float delta = row[0] + row[1 + act[b]] - mean - y;
            sum_sq += delta * delta;
            const float dq = delta * (2.0f / B);
            float *d = dva + (long)b * HW;
            d[0] = dq;
            for (int a = 0; a < A; a++) d[1 + a] = dq * (-1.0f / A);
            d[1 + act[b]] += dq;
        }
        loss[g] = sum_sq / B;
        PHASE(3);

        /* backward. heads: d[wv | wa] = h2^T dva, d[bv | ba] = column sums of dva */
        gemm(H2, HW, B, h2row, 1, dva, HW, dwh, HW, NULL, 0, NULL, 0, NULL);
        column_sums(B, HW, dva, dbh);
        /* d_h2 = dva [wv | wa]^T (the heads' rows: only the first 1 + A of the padded transpose), through h2's ReLU */
        transpose(H2, HW, wh, wh_t);
        gemm(B, H2, NH, dvarow, 0, wh_t, H2, dh2, H2, NULL, 0, h2, H2, &pf);
        column_sums(B, H2, dh2, grad[3]);
        PHASE(4);
        /* dw2 = h1^T d_h2 */
        gemm(H1, H2, B, h1row, 1, dh2, H2, grad[2], H2, NULL, 0, NULL, 0, &pf);
        PHASE(5);
        /* d_h1 = d_h2 w2^T, through h1's ReLU: w2 transposed first, so that the product reads it by rows */
        transpose(H1, H2, w2, w2_t);
        for (int b = 0; b < B; b++) h2row[b] = dh2 + (long)b * H2; /* (rows of d_h2 for this product only) */
        gemm(B, H1, H2, h2row, 0, w2_t, H1, dh1, H1, NULL, 0, h1, H1, &pf);
        for (int b = 0; b < B; b++) h2row[b] = h2 + (long)b * H2;
        column_sums(B, H1, dh1, grad[1]);
        PHASE(6);
        /* dw1 = x^T d_h1 (the observations' own gradient is never needed) */
        gemm(O, H1, B, xrow, 1, dh1, H1, grad[0], H1, NULL, 0, NULL, 0, &pf);
        PHASE(7);
        /* the heads' gradients in the parameters' layouts */
        for (int j = 0; j < H2; j++) {
            grad[4][j] = dwh[(long)j * HW];
            for (int a = 0; a < A; a++) grad[6][(long)j * A + a] = dwh[(long)j * HW + 1 + a];
        }
        grad[5][0] = dbh[0];
        for (int a = 0; a < A; a++) grad[7][a] = dbh[1 + a];

        if (grad_out[0])
            for (int t = 0; t < 8; t++) memcpy(grad_out[t] + g * size[t], grad[t], sizeof(float) * size[t]);

        PHASE(8);

        /* Adam, while this network's parameters and gradients are still in cache */
        for (int t = 0; t < 8; t++)
            adam(size[t], params[t] + g * size[t], exp_avg[t] + g * size[t], exp_avg_sq[t] + g * size[t], grad[t], &opt);
        PHASE(9);
        if (act_q && tparams[0]) { /* Q of the newest step's next observation under the updated network, while
                                      it is in cache: what the next act will most likely ask for */
            const float *p[8], *xnew[1] = {new_obs + new_row[g] * O};
            for (int t = 0; t < 8; t++) p[t] = params[t] + g * size[t];
            q_rows(1, O, H1, H2, A, p, xnew, h1row, h2row, h1, h2, va, wh, bh, act_q + (long)g * A, NULL);
        }
    }
    free(scratch);
    free(xrow);
    return 0;
}

/* Q-values of networks [g_lo, g_hi) for M observations each: q [G, M, A] = V + A - mean(A) of network g at
   obs[rows[g * M + m]]. The parameters as in boxpush_dqn_update. Acting (M = 1 per network), the TD
   targets of a stored step (M = 1) or of the whole memory after a target copy, and evaluation's teams.
   Returns 0, or -1 if the scratch memory could not be allocated. */
int boxpush_dueling_q(int g_lo, int g_hi, int M, int O, int H1, int H2, int A, float *const *params,
                      const float *obs, const int64_t *rows, float *q) {
    const long size[8] = {(long)O * H1, H1, (long)H1 * H2, H2, H2, 1, (long)H2 * A, A};
    const int chunk = M < 256 ? M : 256; /* rows at a time: bounds the activations for a whole memory */
    float *scratch = aligned_alloc(64, sizeof(float) * (((long)chunk * (H1 + H2 + 16) + (long)H2 * 16 + 16 + 15) / 16 * 16));
    const float **xrow = malloc(sizeof(float *) * chunk * 3);
    if (!scratch || !xrow) {
        free(scratch);
        free(xrow);
        return -1;
    }
    const float **h1row = xrow + chunk, **h2row = xrow + 2 * chunk;
    float *h1 = scratch, *h2 = h1 + (long)chunk * H1, *va = h2 + (long)chunk * H2, *wh = va + (long)chunk * 16;
    float *bh = wh + (long)H2 * 16;
    memset(wh, 0, sizeof(float) * ((long)H2 * 16 + 16)); /* the heads' padding columns stay 0 */
    for (int m = 0; m < chunk; m++) {
        h1row[m] = h1 + (long)m * H1;
        h2row[m] = h2 + (long)m * H2;
    }
    for (int g = g_lo; g < g_hi; g++) {
        const float *p[8];
        for (int t = 0; t < 8; t++) p[t] = params[t] + g * size[t];
        stream_t pf = {.n = 0, .seg = 0, .off = 0};
        if (g + 1 < g_hi)
            for (int t = 0; t < 8; t++) stream_add(&pf, params[t] + (g + 1) * size[t], sizeof(float) * size[t]);
        for (int m0 = 0; m0 < M; m0 += chunk) {
            const int mc = M - m0 < chunk ? M - m0 : chunk;
            for (int m = 0; m < mc; m++) xrow[m] = obs + rows[(long)g * M + m0 + m] * O;
            q_rows(mc, O, H1, H2, A, p, xrow, h1row, h2row, h1, h2, va, wh, bh, q + ((long)g * M + m0) * A, &pf);
        }
    }
    free(scratch);
    free(xrow);
    return 0;
}
