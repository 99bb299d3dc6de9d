/* One SIS step (Table 3.1) for the analytic factors, in C: the native form of inference/fused.py.
 *
 * Same model and same numbers as inference.fused._step (tests compare them given the same random
 * numbers): x' = x + sigma * noise (3.11); log-factor = target attraction (3.13) on the predicted
 * head + obstacle repulsion (3.14) over the near (link, obstacle) pairs + the measurement (3.15)
 * or (5.2.3); then `rounds` rounds of re-weighting with systematic or stratified resampling, the
 * weighted-mean estimate, and a final resampling when the ESS is under the threshold. The
 * degeneracy rule of inference/base.py: NaN and +inf log-factors count as -inf, and a round whose
 * weights are all zero is dropped.
 *
 * With `mnsf` set, the obstacle factor is DecBC's multi-neural-stimulus function (4.19) over the
 * step's interaction groups instead (inference.decoupled.MNSF, the same terms).
 *
 * Arrays are particle-minor (structure of arrays, [row][particle]) inside, so that the loops over
 * particles vectorise; expf/logf/cosf/sinf then come from glibc's vector maths (libmvec).
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

/* the vector variants libmvec provides (math-vector.h declares them only under -ffast-math,
 * which would also drop the NaN and infinity checks this step relies on) */
__attribute__((simd("notinbranch"))) float expf(float);
__attribute__((simd("notinbranch"))) float logf(float);
__attribute__((simd("notinbranch"))) float cosf(float);
__attribute__((simd("notinbranch"))) float sinf(float);

typedef struct {
    int32_t n, links, dim, rounds, stratified, has_input, measurement; /* 0 none, 1 (3.15), 2 (5.2.3) */
    int32_t mnsf; /* 1: the obstacle factor is the MNSF (4.19) of DecBC instead of (3.14) */
    float ess_threshold;
    float speed_gain, speed_offset, turn_gain, horizon, omega, phase_lag, link_length; /* speed: offset + gain * A */
    float sigma_a, sigma_r, alpha_r, max_exp;
    float sigma_m, particle_var, sigma_o;
    float sigma_c, reach; /* the MNSF's link-constraint and stimulus-propagation (4.15) */
} Plan;

/* The step's interaction groups for the MNSF (inference.decoupled.MNSF._plan): objects ordered by
 * group, group g holding objects group_start[g] .. group_start[g+1]-1; per object its centre,
 * radius and the first (state) link it touches; per consecutive link pair touching an object,
 * the object and the two state links. */
typedef struct {
    int32_t n_objects, n_pairs, n_groups;
    const float *obj_x, *obj_y, *obj_r;
    const int64_t *first, *pair_obj, *pair_a, *pair_b, *group_start;
    float *term; /* scratch [n_objects][n] */
} Groups;

/* scratch sizes, in floats and in int64 */
int64_t pgm_sis_work_floats(const Plan *p) { /* x', incr, lw, w; then input_factor's rows */
    return (int64_t)p->n * (p->links * p->dim + 3 + 2 * p->links + 5 * (p->links + 1) + 10);
}
int64_t pgm_sis_work_ints(const Plan *p) { return 3 * (int64_t)p->n; }
int32_t pgm_sis_abi(void) { return 3; }

/* the first 16 hex digits of this file's SHA-256, put in by the build (setup.py) */
#ifndef PGM_SIS_SOURCE_DIGEST
#define PGM_SIS_SOURCE_DIGEST "unknown"
#endif
const char *pgm_sis_source_digest(void) { return PGM_SIS_SOURCE_DIGEST; }

/* (3.14) for one (link, obstacle) pair: log(1 - exp(-min(d^2 / sigma_r^2, top)) / alpha_r), d the
 * distance from the link centre (ex, ey from the obstacle's centre) to the obstacle's edge */
static inline float repulsion(float ex, float ey, float r, float inv_s2, float inv_alpha, float top)
{
    float d = sqrtf(ex * ex + ey * ey) - r;
    d = d > 0.0f ? d : 0.0f;
    float arg = d * d * inv_s2;
    arg = arg < top ? arg : top;
    return logf(1.0f - expf(-arg) * inv_alpha);
}

/* log MNSF (4.19) = sum over groups of log sum over their objects of
 *   exp( object-link-stimulus of the first link + sum over the object's consecutive link pairs of
 *        log p(v^b | v^a, o) - log p(v^b | v^a) )
 * on the predicted link centres cx, cy [links+1][n] (state link l is link l+1); v = x' - x. */
static void mnsf_factor(const Plan *p, const Groups *g, const float *restrict x, const float *restrict xn,
                        const float *restrict cx, const float *restrict cy, float *restrict incr)
{
    const int n = p->n, L = p->links, D = p->dim, LD = L * D;
    const float inv_s2 = 1.0f / (p->sigma_r * p->sigma_r), inv_alpha = 1.0f / p->alpha_r, top = p->max_exp;
    const float inv_c2 = 1.0f / (p->sigma_c * p->sigma_c);
    for (int c = 0; c < g->n_objects; c++) { /* object-link-stimulus p(o^k | v^0) */
        const int64_t f = g->first[c] + 1;
        const float *ux = cx + f * n, *uy = cy + f * n;
        const float ox = g->obj_x[c], oy = g->obj_y[c], r = g->obj_r[c];
        float *t = g->term + (int64_t)c * n;
        for (int i = 0; i < n; i++) t[i] = repulsion(ux[i] - ox, uy[i] - oy, r, inv_s2, inv_alpha, top);
    }
    for (int q = 0; q < g->n_pairs; q++) { /* stimulus-propagation over link-constraint, (4.15) */
        const int64_t c = g->pair_obj[q], a = g->pair_a[q], b = g->pair_b[q];
        const float *ux = cx + (b + 1) * n, *uy = cy + (b + 1) * n;
        const float ox = g->obj_x[c], oy = g->obj_y[c], r = g->obj_r[c];
        float *t = g->term + c * n;
        for (int i = 0; i < n; i++) {
            const float ex = ux[i] - ox, ey = uy[i] - oy;
            float gap = sqrtf(ex * ex + ey * ey) - r;
            gap = gap > 0.0f ? gap : 0.0f;
            const float var = p->sigma_c * p->sigma_c * 0.5f * (1.0f + gap / p->reach);
            float quad = 0.0f;
            for (int e = 0; e < D; e++) {
                const float va = xn[(int64_t)i * LD + a * D + e] - x[(int64_t)i * LD + a * D + e];
                const float vb = xn[(int64_t)i * LD + b * D + e] - x[(int64_t)i * LD + b * D + e];
                const float z = vb - va;
                quad += z * z;
            }
            t[i] += -0.5f * quad / var + 0.5f * quad * inv_c2 - 0.5f * (float)D * logf(var * inv_c2);
        }
    }
    for (int k = 0; k < g->n_groups; k++) { /* product over groups of sums over their objects */
        const int64_t lo = g->group_start[k], hi = g->group_start[k + 1];
        for (int i = 0; i < n; i++) {
            float m = -INFINITY;
            for (int64_t c = lo; c < hi; c++) { const float v = g->term[c * n + i]; m = v > m ? v : m; }
            if (m == -INFINITY) { incr[i] = -INFINITY; continue; }
            double acc = 0.0;
            for (int64_t c = lo; c < hi; c++) acc += exp((double)(g->term[c * n + i] - m));
            incr[i] += m + (float)log(acc);
        }
    }
}

static void input_factor(const Plan *p, const float *restrict xn, const float *restrict sc, int32_t n_yaw,
                         const float *restrict yaw, int32_t P, const int64_t *restrict pair_link,
                         const float *restrict pair_x, const float *restrict pair_y, const float *restrict pair_r,
                         const Groups *groups, const float *restrict x, float *restrict incr, float *restrict ws)
{
    const int n = p->n, L = p->links, D = p->dim, K = L + 1;
    float *restrict amp = ws, *restrict off = amp + (int64_t)L * n;
    float *restrict lh = off + (int64_t)L * n;          /* link headings [K][n] */
    float *restrict dx = lh + (int64_t)K * n, *restrict dy = dx + (int64_t)K * n;
    float *restrict cx = dy + (int64_t)K * n, *restrict cy = cx + (int64_t)K * n;
    float *restrict hx = cy + (int64_t)K * n, *restrict hy = hx + n, *restrict mid = hy + n, *restrict stp = mid + n;
    float *restrict ma = stp + n, *restrict mo = ma + n, *restrict shift = mo + n, *restrict sx = shift + n,
          *restrict sy = sx + n, *restrict tmp = sy + n;
    const float h = p->horizon, c_turn = p->turn_gain * h, half = 0.5f * p->link_length;
    /* the body's direction of travel: the circular mean of the link yaws */
    double s_sin = 0.0, s_cos = 0.0;
    for (int k = 0; k < n_yaw; k++) { s_sin += sin(yaw[k]); s_cos += cos(yaw[k]); }
    const float heading = (float)atan2(s_sin / n_yaw, s_cos / n_yaw);
    float wave[L > 0 ? L : 1];
    for (int j = 0; j < L; j++) wave[j] = sinf(p->phase_lag * (float)(j + 1) + p->omega * (sc[2] + h));
    for (int i = 0; i < n; i++)
        for (int j = 0; j < L; j++) {
            amp[(int64_t)j * n + i] = xn[((int64_t)i * L + j) * D];
            off[(int64_t)j * n + i] = xn[((int64_t)i * L + j) * D + 1];
        }
    for (int i = 0; i < n; i++) { ma[i] = 0.0f; mo[i] = 0.0f; lh[i] = 0.0f; shift[i] = 0.0f; }
    for (int j = 0; j < L; j++) {
        const float *a = amp + (int64_t)j * n, *o = off + (int64_t)j * n;
        float *prev = lh + (int64_t)j * n, *cur = lh + (int64_t)(j + 1) * n;
        for (int i = 0; i < n; i++) {
            ma[i] += a[i];
            mo[i] += o[i];
            cur[i] = prev[i] + (a[i] * wave[j] + o[i]);  /* relative heading: the joint angles' running sum */
            shift[i] += cur[i];
        }
    }
    for (int i = 0; i < n; i++) {
        const float mean_off = mo[i] / (float)L;
        shift[i] = (heading - c_turn * mean_off) - shift[i] / (float)K;
        mid[i] = heading - 0.5f * c_turn * mean_off;
        stp[i] = (p->speed_offset + p->speed_gain * (ma[i] / (float)L)) * h; /* models.kinematics.forward_speed */
    }
    for (int k = 0; k < K; k++) {
        float *row = lh + (int64_t)k * n;
        for (int i = 0; i < n; i++) row[i] += shift[i];
    }
    const int64_t kn = (int64_t)K * n;
    for (int64_t e = 0; e < kn; e++) dx[e] = cosf(lh[e]);
    for (int64_t e = 0; e < kn; e++) dy[e] = sinf(lh[e]);
    for (int i = 0; i < n; i++) tmp[i] = cosf(mid[i]);
    for (int i = 0; i < n; i++) hx[i] = sc[0] + stp[i] * tmp[i];
    for (int i = 0; i < n; i++) tmp[i] = sinf(mid[i]);
    for (int i = 0; i < n; i++) hy[i] = sc[1] + stp[i] * tmp[i];
    if (sc[6] != 0.0f) { /* (3.13) */
        const float c = -sc[6] / (p->sigma_a * p->sigma_a);
        for (int i = 0; i < n; i++) {
            const float ex = hx[i] - sc[3], ey = hy[i] - sc[4];
            incr[i] += c * (ex * ex + ey * ey);
        }
    }
    /* link centres: head - (l/2)(2 S_k - d_k - d_0) */
    for (int i = 0; i < n; i++) { sx[i] = 0.0f; sy[i] = 0.0f; }
    for (int k = 0; k < K; k++) {
        const float *ux = dx + (int64_t)k * n, *uy = dy + (int64_t)k * n;
        float *ox = cx + (int64_t)k * n, *oy = cy + (int64_t)k * n;
        for (int i = 0; i < n; i++) {
            sx[i] += ux[i];
            sy[i] += uy[i];
            ox[i] = hx[i] - half * (2.0f * sx[i] - ux[i] - dx[i]);
            oy[i] = hy[i] - half * (2.0f * sy[i] - uy[i] - dy[i]);
        }
    }
    if (p->mnsf) {
        if (groups && groups->n_groups) mnsf_factor(p, groups, x, xn, cx, cy, incr);
        return;
    }
    /* (3.14) over the near pairs */
    const float inv_s2 = 1.0f / (p->sigma_r * p->sigma_r), inv_alpha = 1.0f / p->alpha_r, top = p->max_exp;
    for (int q = 0; q < P; q++) {
        const int64_t l = pair_link[q];
        if (l < 0 || l >= K) continue; /* checked in Python; never read out of bounds */
        const float *ux = cx + l * n, *uy = cy + l * n;
        const float ox = pair_x[q], oy = pair_y[q], r = pair_r[q];
        for (int i = 0; i < n; i++) incr[i] += repulsion(ux[i] - ox, uy[i] - oy, r, inv_s2, inv_alpha, top);
    }
}

int32_t pgm_sis_step(const Plan *p, const float *restrict x, const float *restrict log_w, const float *restrict noise,
                     const float *restrict offsets, const float *restrict sigma, int32_t n_sigma,
                     const float *restrict scalars, int32_t n_yaw, const float *restrict yaw, int32_t P,
                     const int64_t *restrict pair_link, const float *restrict pair_x, const float *restrict pair_y,
                     const float *restrict pair_r, const Groups *groups, const float *restrict q, float *restrict ws,
                     double *restrict cdf,
                     int64_t *restrict iws, float *restrict state, float *restrict est_x, float *restrict est_lw,
                     float *restrict next_x, float *restrict next_lw, float *restrict out)
{
    const int n = p->n, L = p->links, D = p->dim, LD = L * D;
    const int64_t m = (int64_t)n * LD;
    if (n < 1 || L < 1 || D < 1 || p->rounds < 1 || n_sigma < 1) return 1;
    if (p->has_input && D < 2) return 2;
    float *restrict xn = ws, *restrict incr = xn + m, *restrict lw = incr + n, *restrict w = lw + n;
    float *restrict scratch = w + n;
    int64_t *restrict anc = iws, *restrict idx = anc + n, *restrict tmp = idx + n;
    /* (3.11): the proposal is the dynamics */
    if (n_sigma == 1) {
        for (int64_t e = 0; e < m; e++) xn[e] = x[e] + sigma[0] * noise[e];
    } else {
        for (int64_t e = 0; e < m; e++) xn[e] = x[e] + sigma[e % D] * noise[e];
    }
    for (int i = 0; i < n; i++) incr[i] = 0.0f;
    if (p->has_input)
        input_factor(p, xn, scalars, n_yaw, yaw, P, pair_link, pair_x, pair_y, pair_r, groups, x, incr, scratch);
    if (p->measurement && scalars[5] != 0.0f) {
        const float v8 = 1.0f / (8.0f * p->particle_var), im = 1.0f / (p->sigma_m * p->sigma_m);
        const float ig = 0.5f / (p->sigma_o * p->sigma_o);
        const float cg = (float)(LD * (log((double)p->sigma_o) + 0.5 * log(2.0 * M_PI)));
        for (int i = 0; i < n; i++) {
            const float *row = xn + (int64_t)i * LD;
            float ss = 0.0f;
            for (int j = 0; j < LD; j++) { const float e = row[j] - q[j]; ss += e * e; }
            if (p->measurement == 1) { const float dm = ss * v8; incr[i] -= dm * dm * im; }
            else incr[i] -= ss * ig + cg;
        }
    }
    for (int i = 0; i < n; i++)
        if (isnan(incr[i]) || incr[i] == INFINITY) incr[i] = -INFINITY;
    /* the rounds (Table 3.1) */
    for (int i = 0; i < n; i++) anc[i] = i;
    int dead_rounds = 0;
    float top = -INFINITY;
    double total = 0.0;
    for (int j = 0; j < p->rounds; j++) {
        top = -INFINITY;
        for (int i = 0; i < n; i++) {
            const float v = (j ? 0.0f : log_w[i]) + incr[anc[i]];
            lw[i] = v;
            top = v > top ? v : top;
        }
        if (top == -INFINITY) { /* every weight zero: this weighting is dropped */
            dead_rounds++;
            for (int i = 0; i < n; i++) { lw[i] = j ? 0.0f : log_w[i]; top = lw[i] > top ? lw[i] : top; }
        }
        for (int i = 0; i < n; i++) w[i] = expf(lw[i] - top);
        total = 0.0;
        for (int i = 0; i < n; i++) { total += w[i]; cdf[i] = total; }
        const float *u0 = offsets + (int64_t)j * (p->stratified ? n : 1);
        int k = 0;
        for (int i = 0; i < n; i++) { /* searchsorted(cdf, u, right=True) on sorted u: a merge */
            const double u = ((double)i + (double)u0[p->stratified ? i : 0]) / (double)n * total;
            while (k < n - 1 && cdf[k] <= u) k++;
            idx[i] = k;
        }
        if (j < p->rounds - 1) {
            for (int i = 0; i < n; i++) tmp[i] = anc[idx[i]];
            int64_t *swap = anc; anc = tmp; tmp = swap;
        }
    }
    const float log_total = (float)log(total);
    double sq = 0.0;
    for (int e = 0; e < LD; e++) state[e] = 0.0f;
    double acc[LD > 0 ? LD : 1];
    for (int e = 0; e < LD; e++) acc[e] = 0.0;
    for (int i = 0; i < n; i++) {
        const double wn = (double)w[i] / total;
        sq += wn * wn;
        est_lw[i] = (lw[i] - top) - log_total;
        const float *src = xn + anc[i] * LD;
        float *dst = est_x + (int64_t)i * LD;
        memcpy(dst, src, sizeof(float) * LD);
        for (int e = 0; e < LD; e++) acc[e] += wn * src[e];
    }
    for (int e = 0; e < LD; e++) state[e] = (float)acc[e];
    const double ess = 1.0 / sq;
    const int resample = ess < (double)p->ess_threshold * n;
    if (resample) {
        const float uniform = -logf((float)n);
        for (int i = 0; i < n; i++) {
            memcpy(next_x + (int64_t)i * LD, est_x + idx[i] * LD, sizeof(float) * LD);
            next_lw[i] = uniform;
        }
    } else {
        memcpy(next_x, est_x, sizeof(float) * m);
        memcpy(next_lw, est_lw, sizeof(float) * n);
    }
    out[0] = (float)ess;
    out[1] = (float)resample;
    out[2] = (float)dead_rounds;
    return 0;
}
