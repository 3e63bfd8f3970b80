/* tests/test_kernel_builds.py: calls the native kernel's two entries (three updates, then Q-values) on fixed
   pseudo-random inputs and prints every output float as hex, so that builds for other CPUs can be compared. */
#include <stdio.h>

#include "dqn_kernel.c" /* (compiled with -I boxpush/learners: the kernel's own types and entries) */

static uint64_t rng_state = 88172645463325252ull;
static float rnd(void) {
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (float)((rng_state >> 40) / 16777216.0) - 0.5f;
}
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
    for (int step = 1; step <= 3; step++) {
        const float b1 = 0.9f, b2 = 0.999f;
        float bc1 = 1, bc2 = 1;
        for (int s = 0; s < step; s++) { bc1 *= b1; bc2 *= b2; }
        boxpush_dqn_args a = {.B = B, .O = O, .H1 = H1, .H2 = H2, .A = A, .obs = obs, .rows = rows, .action = act,
                              .target = target, .new_obs = obs, .new_row = new_row, .new_cell = new_cell,
                              .new_reward = new_r, .new_discount = new_d, .act_q = actq, .loss = loss, .beta1 = b1,
                              .beta2 = b2, .eps = 1e-8f, .step_size = 1e-3f / (1 - bc1),
                              .bias_correction2_sqrt = sqrtf(1 - bc2)};
        for (int t = 0; t < 8; t++) { a.params[t] = p[t]; a.exp_avg[t] = m[t]; a.exp_avg_sq[t] = v[t]; a.tparams[t] = tp[t]; }
        if (boxpush_dqn_update(0, G, &a)) return 1;
    }
    boxpush_dueling_q(0, G, 7, O, H1, H2, A, p, obs, qrows, q);
    union { float f; uint32_t u; } c;
#define DUMP(arr, n) for (long i = 0; i < (n); i++) { c.f = (arr)[i]; printf("%08x\n", c.u); }
    DUMP(loss, G) DUMP(actq, G * A) DUMP(q, G * 7 * A) DUMP(target, G * B)
    for (int t = 0; t < 8; t++) { DUMP(p[t], G * size[t]) DUMP(v[t], G * size[t]) }
    return 0;
}
