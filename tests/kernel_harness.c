/* tests/test_kernel_builds.py: calls the native kernel's two entries (three updates, then Q-values) on fixed
   pseudo-random inputs and prints every output float as hex, so that builds for other CPUs can be compared. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
int boxpush_dqn_update(int, int, int, int, int, int, int, float *const *, float *const *, float *const *,
                       float *const *, const float *, const int64_t *, const int64_t *, float *, const int64_t *,
                       float *const *, const float *, const int64_t *, const int64_t *, const float *,
                       const float *, float *, float *, float, float, float, float, float);
int boxpush_dueling_q(int, int, int, int, int, int, int, float *const *, const float *, const int64_t *, float *);
static uint64_t st = 88172645463325252ull;
static float rnd(void) { st ^= st << 13; st ^= st >> 7; st ^= st << 17; return (float)((st >> 40) / 16777216.0) - 0.5f; }
int main(void) {
    enum { G = 5, B = 32, O = 76, H1 = 64, H2 = 128, A = 6, ROWS = 300 };
    const long size[8] = {O * H1, H1, H1 * H2, H2, H2, 1, H2 * A, A};
    float *p[8], *m[8], *v[8], *tp[8];
    for (int t = 0; t < 8; t++) {
        p[t] = malloc(sizeof(float) * G * size[t]); m[t] = calloc(G * size[t], sizeof(float));
        v[t] = calloc(G * size[t], sizeof(float)); tp[t] = malloc(sizeof(float) * G * size[t]);
        for (long i = 0; i < G * size[t]; i++) { p[t][i] = rnd() * 0.3f; tp[t][i] = rnd() * 0.3f; }
    }
    float *obs = malloc(sizeof(float) * ROWS * O), target[G * B], loss[G], actq[G * A], q[G * 7 * A];
    for (long i = 0; i < ROWS * O; i++) obs[i] = rnd() * 2;
    int64_t rows[G * B], act[G * B], qrows[G * 7], new_row[G], new_cell[G];
    float new_r[G], new_d[G];
    for (int i = 0; i < G * B; i++) { rows[i] = (int64_t)((rnd() + 0.5f) * (ROWS - 1)); act[i] = (int64_t)((rnd() + 0.5f) * (A - 0.01f)); target[i] = rnd(); }
    for (int g = 0; g < G; g++) { new_row[g] = g * 7; new_cell[g] = g * B + 3; new_r[g] = rnd(); new_d[g] = 0.99f; }
    for (int i = 0; i < G * 7; i++) qrows[i] = i * 3;
    float *none[8] = {0};
    for (int step = 1; step <= 3; step++) {
        const float b1 = 0.9f, b2 = 0.999f;
        float bc1 = 1, bc2 = 1;
        for (int s = 0; s < step; s++) { bc1 *= b1; bc2 *= b2; }
        if (boxpush_dqn_update(0, G, B, O, H1, H2, A, p, m, v, none, obs, rows, act, target, NULL, tp, obs, new_row,
                               new_cell, new_r, new_d, actq, loss, b1, b2, 1e-8f, 1e-3f / (1 - bc1), __builtin_sqrtf(1 - bc2)))
            return 1;
    }
    boxpush_dueling_q(0, G, 7, O, H1, H2, A, p, obs, qrows, q);
    union { float f; uint32_t u; } c;
#define DUMP(arr, n) for (long i = 0; i < (n); i++) { c.f = (arr)[i]; printf("%08x\n", c.u); }
    DUMP(loss, G) DUMP(actq, G * A) DUMP(q, G * 7 * A) DUMP(target, G * B)
    for (int t = 0; t < 8; t++) { DUMP(p[t], G * size[t]) DUMP(v[t], G * size[t]) }
    return 0;
}
