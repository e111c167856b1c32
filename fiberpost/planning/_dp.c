/* The inner relaxation of fiberpost's dynamic programme (eq. 15 of Gao,
 * Pashkevich, Caro 2017), one layer at a time, exact with pruning.
 *
 * Nodes of a layer are (k, c): q_p sample k, turn variant c. For a target node
 * of layer i+1 the predecessors of layer i are scanned at q_p offsets
 * s = 0, 1, 2, ... (k + s before k - s, variants ascending). An edge costs at
 * least s * e1_cost (the E1 term of eq. 12), so the scan stops as soon as
 *   min over |k' - k| >= s of (dmin[k'] + |k' - k| * e1_cost) >= best,
 * evaluated from prefix/suffix minima (left, right). Ties keep the first
 * predecessor found, so the result is deterministic. Edges listed in
 * (ban_from, ban_to) (nban pairs: node of layer i, node of layer i+1) are
 * left out: the collision-aware search removes edges whose motion collides.
 *
 * Loaded with ctypes; the module init below only exists so that the file
 * builds as an ordinary extension module. */
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#define SENTINEL 1e6   /* stands for a missing axis value; such nodes are masked out */

static PyModuleDef dp_module = {PyModuleDef_HEAD_INIT, "_dp", NULL, -1, NULL};
PyMODINIT_FUNC PyInit__dp(void) { return PyModule_Create(&dp_module); }

#ifdef _WIN32
#define FP_EXPORT __declspec(dllexport)
#else
#define FP_EXPORT
#endif

/* Edge weight of eq. (12) with an optional floor t_min on the segment time,
 * abandoned (returns INFINITY) once it cannot beat limit - d_from. */
static inline double edge(const double *qn, const double *qp, const double *inv_v, int dof,
                          double base, double budget)
{
    double w = base;
    for (int j = 0; j < dof; ++j) {
        double t = fabs(qn[j] - qp[j]) * inv_v[j];
        if (t > w) {
            w = t;
            if (w >= budget) return INFINITY;
        }
    }
    return w;
}

FP_EXPORT void fp_relax_layer(int m, int nv, int dof,
                              const double *q_prev, const double *q_next,
                              const double *d_prev, const uint8_t *mask_next,
                              const double *inv_v, double e1_cost, double t_min,
                              const double *dmin, const double *left, const double *right,
                              const int64_t *ban_from, const int64_t *ban_to, int nban,
                              double *d_next, int64_t *pred)
{
    for (int k = 0; k < m; ++k) {
        for (int c = 0; c < nv; ++c) {
            int64_t node = (int64_t)k * nv + c;
            double best = INFINITY;
            int64_t arg = -1;
            if (!mask_next[node]) {
                d_next[node] = INFINITY;
                pred[node] = -1;
                continue;
            }
            const double *qn = q_next + node * dof;
            for (int s = 0; s < m; ++s) {
                if (s > 0) {
                    double bound = INFINITY;
                    if (k + s < m) bound = right[k + s] - k * e1_cost;
                    if (k - s >= 0) {
                        double b = left[k - s] + k * e1_cost;
                        if (b < bound) bound = b;
                    }
                    if (bound >= best) break;
                }
                double base = s * e1_cost;
                if (base < t_min) base = t_min;
                for (int side = 0; side < (s == 0 ? 1 : 2); ++side) {
                    int kp = side == 0 ? k + s : k - s;
                    if (kp < 0 || kp >= m) continue;
                    if (dmin[kp] + base >= best) continue;
                    for (int cp = 0; cp < nv; ++cp) {
                        int64_t from = (int64_t)kp * nv + cp;
                        double dp = d_prev[from];
                        if (!(dp + base < best)) continue;
                        double w = edge(qn, q_prev + from * dof, inv_v, dof, base, best - dp);
                        double total = dp + w;
                        if (total < best) {
                            int banned = 0;
                            for (int b = 0; b < nban; ++b)
                                if (ban_to[b] == node && ban_from[b] == from) banned = 1;
                            if (banned) continue;
                            best = total;
                            arg = from;
                        }
                    }
                }
            }
            d_next[node] = best;
            pred[node] = arg;
        }
    }
}

/* The nodes of layer i for posture p: axis values (m x nv x dof, missing ones
 * as the sentinel) and the admissible ones (mask). values (n x m x P x width)
 * holds every axis's in-limit values side by side (NaN where none); column[c *
 * dof + j] is the column of axis j in turn variant c; cause (n x m x P) is 0
 * for nodes that passed the filters. */
static int layer_nodes(int i, int m, int P, int width, int nv, int dof, const double *values, const int8_t *cause,
                       int p, const int64_t *column, double *q, uint8_t *mask)
{
    int any = 0;
    for (int k = 0; k < m; ++k) {
        size_t cell = ((size_t)i * m + k) * P + p;
        const double *row = values + cell * width;
        for (int c = 0; c < nv; ++c) {
            double *out = q + ((size_t)k * nv + c) * dof;
            int ok = cause[cell] == 0;
            for (int j = 0; j < dof; ++j) {
                double v = row[column[c * dof + j]];
                if (isnan(v)) {
                    ok = 0;
                    v = SENTINEL;
                }
                out[j] = v;
            }
            mask[(size_t)k * nv + c] = (uint8_t)ok;
            any |= ok;
        }
    }
    return any;
}

/* The whole course for one posture p: layer after layer, its nodes
 * (layer_nodes), the bounds of the scan (dmin, left, right) and
 * fp_relax_layer. t_min (n - 1) puts a floor on each segment's time; the bans
 * of layer i are ban_from/ban_to[ban_start[i] .. ban_start[i + 1]). On return
 * d (m x nv) holds the cost-to-come of the last layer and pred (n x m x nv)
 * every node's predecessor (layer 0: -1). Returns 0, or 1 when a layer has
 * no reachable node (the posture cannot lay the course). Work: q_a, q_b
 * (m x nv x dof), mask_work, d_work (m x nv), dmin, left, right (m). */
FP_EXPORT int fp_solve_course(int n, int m, int P, int width, int nv, int dof, const double *values,
                              const int8_t *cause, int p, const int64_t *column,
                              const double *inv_v, double e1_cost, const double *t_min,
                              const int64_t *ban_start, const int64_t *ban_from, const int64_t *ban_to,
                              double *d, int64_t *pred, double *q_a, double *q_b, uint8_t *mask_work,
                              double *d_work, double *dmin, double *left, double *right)
{
    int64_t layer = (int64_t)m * nv;
    double *q_prev = q_a, *q_next = q_b;
    if (!layer_nodes(0, m, P, width, nv, dof, values, cause, p, column, q_prev, mask_work)) return 1;
    for (int64_t node = 0; node < layer; ++node) {
        d[node] = mask_work[node] ? 0.0 : INFINITY;
        pred[node] = -1;
    }
    for (int i = 0; i + 1 < n; ++i) {
        if (!layer_nodes(i + 1, m, P, width, nv, dof, values, cause, p, column, q_next, mask_work)) return 1;
        for (int k = 0; k < m; ++k) {
            double low = INFINITY;
            for (int c = 0; c < nv; ++c)
                if (d[(int64_t)k * nv + c] < low) low = d[(int64_t)k * nv + c];
            dmin[k] = low;
        }
        double run = INFINITY;
        for (int k = m - 1; k >= 0; --k) {
            double v = dmin[k] + k * e1_cost;
            if (v < run) run = v;
            right[k] = run;
        }
        run = INFINITY;
        for (int k = 0; k < m; ++k) {
            double v = dmin[k] - k * e1_cost;
            if (v < run) run = v;
            left[k] = run;
        }
        int64_t b0 = ban_start[i], nb = ban_start[i + 1] - b0;
        fp_relax_layer(m, nv, dof, q_prev, q_next, d, mask_work, inv_v, e1_cost, t_min[i], dmin, left, right,
                       ban_from + b0, ban_to + b0, (int)nb, d_work, pred + (size_t)(i + 1) * layer);
        int any = 0;
        for (int64_t node = 0; node < layer; ++node) {
            d[node] = d_work[node];
            if (d_work[node] < INFINITY) any = 1;
        }
        if (!any) return 1;
        double *swap = q_prev;
        q_prev = q_next;
        q_next = swap;
    }
    return 0;
}

/* Joint envelopes of a layer: per robot joint j, the previous layer's node values sorted (val), with
 * pre[i] = min_{i' <= i} dl - val / v_j and suf[i] = min_{i' >= i} dl + val / v_j, so that the least
 * dl + |x - val| / v_j over every predecessor (eq. 12's term of joint j: a lower bound of any edge into a
 * node whose joint j is at x) is a binary search away. It bounds the nodes a whole turn of a joint away
 * from every predecessor (another turn variant) from below as tightly as the turn costs. */
typedef struct { double value, low; } pair_t;

static int pair_cmp(const void *a, const void *b)
{
    double x = ((const pair_t *)a)->value, y = ((const pair_t *)b)->value;
    return (x > y) - (x < y);
}

static int64_t envelope(int64_t count, int dof, int j, const double *q, const double *dl, const double *inv_v,
                        pair_t *work, double *val, double *pre, double *suf)
{
    int64_t n = 0;
    for (int64_t node = 0; node < count; ++node) {
        if (!(dl[node] < INFINITY)) continue;
        work[n].value = q[node * dof + j];
        work[n].low = dl[node];
        ++n;
    }
    qsort(work, (size_t)n, sizeof(pair_t), pair_cmp);
    double run = INFINITY;
    for (int64_t i = 0; i < n; ++i) {
        val[i] = work[i].value;
        double v = work[i].low - work[i].value * inv_v[j];
        if (v < run) run = v;
        pre[i] = run;
    }
    run = INFINITY;
    for (int64_t i = n - 1; i >= 0; --i) {
        double v = work[i].low + work[i].value * inv_v[j];
        if (v < run) run = v;
        suf[i] = run;
    }
    return n;
}

static double envelope_bound(int64_t n, const double *val, const double *pre, const double *suf, double x,
                             double inv_v)
{
    int64_t lo = 0, hi = n;            /* the first index with val > x */
    while (lo < hi) {
        int64_t mid = (lo + hi) / 2;
        if (val[mid] > x) hi = mid; else lo = mid + 1;
    }
    double bound = INFINITY;
    if (lo > 0) bound = pre[lo - 1] + x * inv_v;
    if (lo < n && suf[lo] - x * inv_v < bound) bound = suf[lo] - x * inv_v;
    return bound;
}

/* A lower bound of d + ext(delta) over the predecessors of a target (grid coordinates coord) whose offsets
 * cost at least e: each has an axis a with |delta_a| >= ceil(e / w_a), so lies at local coordinate x' <=
 * x - c_a or x' >= x + c_a of layer i (x the target's, local to it), where its cost is at least the running
 * minimum there plus w_a |x - x'|. */
static double half_space_bound(int r, const int64_t *coord, const int64_t *o_prev, const int64_t *dims,
                               const int64_t *first, const double *left, const double *right,
                               const double *weights, double e)
{
    double bound = INFINITY;
    for (int a = 0; a < r; ++a) {
        int64_t need = (int64_t)ceil(e / weights[a] - 1e-9);
        if (need < 1) need = 1;
        int64_t x = coord[a] - o_prev[a];
        int64_t lo = x - need, hi = x + need;
        if (lo >= 0) {
            double b = left[first[a] + (lo < dims[a] ? lo : dims[a] - 1)] + weights[a] * x;
            if (b < bound) bound = b;
        }
        if (hi < dims[a]) {
            double b = right[first[a] + (hi > 0 ? hi : 0)] - weights[a] * x;
            if (b < bound) bound = b;
        }
    }
    return bound;
}

/* The course for one posture p over the grid of several redundant axes (r of
 * them): each layer's nodes are a box of dims[0] x ... x dims[r-1] grid
 * samples (m of them, C order) at origin[i * r ...] on the axes' grid, times
 * nv turn variants. An edge from grid offset delta costs at least ext(delta)
 * = max_a |delta_a| * step_a / v_a (the redundant axes' terms of eq. 12); the
 * K offsets (off, K x r) are scanned in ascending off_cost, so the scan of a
 * target stops once lmin + off_cost >= its best (lmin the layer's least lower
 * bound): then no farther predecessor can do better, and the target's value
 * is exact. A target whose scan runs out of offsets keeps its best (an upper
 * bound, du) and as lower bound dl the least of its candidates' and lmin +
 * beyond (beyond <= the cost of any offset not listed). du and dl follow the
 * same recursion: du is the cost of a real path (pred), dl a proven lower
 * bound of the optimum through the node; equal at the end, the optimum is
 * proven. Bans as for fp_solve_course (node numbers local: k * nv + c).
 * Returns 0, or 1 when a layer has no node left. Work: q_a, q_b (m x nv x
 * dof), mask_work (m x nv), du_work, dl_work (m x nv). exact_out: targets
 * whose scan proved them. */
FP_EXPORT int fp_solve_grid(int n, int m, int P, int width, int nv, int dof, int r, const double *values,
                            const int8_t *cause, int p, const int64_t *column, const double *inv_v,
                            const int64_t *dims, const int64_t *origin, int K, const int64_t *off,
                            const double *off_cost, double beyond, const int64_t *half, const double *weights,
                            const double *t_min,
                            const int64_t *ban_start, const int64_t *ban_from, const int64_t *ban_to,
                            double *du, double *dl, int64_t *pred, double *q_a, double *q_b,
                            uint8_t *mask_work, double *du_work, double *dl_work, int64_t *exact_out)
{
    int64_t layer = (int64_t)m * nv;
    double *q_prev = q_a, *q_next = q_b;
    int64_t exact = 0;
    int64_t coord[8], src[8];
    double best_u[64], best_l[64];
    int64_t arg[64];
    if (r > 8 || nv > 64) return 2;
    int64_t total_dims = 0, first[9];
    for (int a = 0; a < r; ++a) {
        first[a] = total_dims;
        total_dims += dims[a];
    }
    /* Per axis a and local coordinate x of the previous layer: the least lower bound of its nodes with that
     * coordinate (marginal), and the running minima left[x] = min_{x' <= x} marginal[x'] - w_a x' and
     * right[x] = min_{x' >= x} marginal[x'] + w_a x' (the half-space bounds outside a target's box). */
    double *marginal = malloc(sizeof(double) * (size_t)total_dims * 3);
    if (!marginal) return 3;
    double *left = marginal + total_dims, *right = left + total_dims;
    pair_t *pairs = malloc(sizeof(pair_t) * (size_t)layer);
    double *env = malloc(sizeof(double) * (size_t)layer * 3 * dof);
    int64_t env_n[64];
    if (!pairs || !env || dof > 64) {
        free(marginal);
        free(pairs);
        free(env);
        return 3;
    }
    if (!layer_nodes(0, m, P, width, nv, dof, values, cause, p, column, q_prev, mask_work)) {
        free(marginal);
        free(pairs);
        free(env);
        return 1;
    }
    for (int64_t node = 0; node < layer; ++node) {
        du[node] = dl[node] = mask_work[node] ? 0.0 : INFINITY;
        pred[node] = -1;
    }
    for (int i = 0; i + 1 < n; ++i) {
        if (!layer_nodes(i + 1, m, P, width, nv, dof, values, cause, p, column, q_next, mask_work)) {
            free(marginal);
            free(pairs);
            free(env);
            return 1;
        }
        double lmin = INFINITY;
        for (int64_t x = 0; x < total_dims; ++x) marginal[x] = INFINITY;
        for (int s = 0; s < m; ++s) {
            double low = INFINITY;
            for (int c = 0; c < nv; ++c)
                if (dl[(int64_t)s * nv + c] < low) low = dl[(int64_t)s * nv + c];
            if (low < lmin) lmin = low;
            if (!(low < INFINITY)) continue;
            int64_t rest = s;
            for (int a = r - 1; a >= 0; --a) {
                int64_t x = first[a] + rest % dims[a];
                if (low < marginal[x]) marginal[x] = low;
                rest /= dims[a];
            }
        }
        for (int j = 0; j < dof; ++j) {
            double *e0 = env + (size_t)j * 3 * layer;
            env_n[j] = envelope(layer, dof, j, q_prev, dl, inv_v, pairs, e0, e0 + layer, e0 + 2 * layer);
        }
        for (int a = 0; a < r; ++a) {
            double run = INFINITY;
            for (int64_t x = 0; x < dims[a]; ++x) {
                double v = marginal[first[a] + x] - weights[a] * x;
                if (v < run) run = v;
                left[first[a] + x] = run;
            }
            run = INFINITY;
            for (int64_t x = dims[a] - 1; x >= 0; --x) {
                double v = marginal[first[a] + x] + weights[a] * x;
                if (v < run) run = v;
                right[first[a] + x] = run;
            }
        }
        const int64_t *o_prev = origin + (size_t)i * r, *o_next = origin + (size_t)(i + 1) * r;
        int64_t b0 = ban_start[i], nb = ban_start[i + 1] - b0;
        int64_t *pred_next = pred + (size_t)(i + 1) * layer;
        for (int t = 0; t < m; ++t) {
            int64_t rest = t;
            for (int a = r - 1; a >= 0; --a) {
                coord[a] = rest % dims[a] + o_next[a];
                rest /= dims[a];
            }
            int active = 0;
            for (int c = 0; c < nv; ++c) {
                best_u[c] = best_l[c] = INFINITY;
                arg[c] = -1;
                active |= mask_work[(int64_t)t * nv + c];
            }
            if (!active) {
                for (int c = 0; c < nv; ++c) {
                    du_work[(int64_t)t * nv + c] = dl_work[(int64_t)t * nv + c] = INFINITY;
                    pred_next[(int64_t)t * nv + c] = -1;
                }
                continue;
            }
            /* rb[c]: the joints' envelopes, a lower bound over every predecessor of node (t, c). */
            double rb[64];
            for (int c = 0; c < nv; ++c) {
                rb[c] = -INFINITY;
                int64_t node = (int64_t)t * nv + c;
                if (!mask_work[node]) continue;
                for (int j = 0; j < dof; ++j) {
                    const double *e0 = env + (size_t)j * 3 * layer;
                    double b = envelope_bound(env_n[j], e0, e0 + layer, e0 + 2 * layer, q_next[node * dof + j],
                                              inv_v[j]);
                    if (b > rb[c]) rb[c] = b;
                }
            }
            int proved = 0;
            double ring_e = -1.0, ring = -INFINITY;
            for (int k = 0; k < K; ++k) {
                double e = off_cost[k];
                if (e != ring_e) {
                    /* The offsets not scanned yet cost at least e: each has an axis with |delta_a| >= e / w_a,
                     * so it lies in one of the half-spaces below, whose bounds the running minima give. */
                    ring_e = e;
                    ring = e > 0 ? half_space_bound(r, coord, o_prev, dims, first, left, right, weights, e) : -INFINITY;
                    if (lmin + e > ring) ring = lmin + e;
                }
                int open = 0;
                for (int c = 0; c < nv; ++c)
                    if (mask_work[(int64_t)t * nv + c] && (ring > rb[c] ? ring : rb[c]) < best_u[c]) open = 1;
                if (!open) {
                    proved = 1;
                    break;
                }
                int64_t s = 0;
                int inside = 1;
                for (int a = 0; a < r; ++a) {
                    src[a] = coord[a] - off[(size_t)k * r + a] - o_prev[a];
                    if (src[a] < 0 || src[a] >= dims[a]) {
                        inside = 0;
                        break;
                    }
                    s = s * dims[a] + src[a];
                }
                if (!inside) continue;
                double base = e > t_min[i] ? e : t_min[i];
                for (int cp = 0; cp < nv; ++cp) {
                    int64_t from = s * nv + cp;
                    double lp = dl[from];
                    if (!(lp < INFINITY)) continue;
                    double up = du[from];
                    const double *qp = q_prev + from * dof;
                    for (int c = 0; c < nv; ++c) {
                        int64_t node = (int64_t)t * nv + c;
                        if (!mask_work[node]) continue;
                        /* abandoned (INFINITY) once it can improve neither value */
                        double room = best_l[c] - lp, room_u = best_u[c] - up;
                        if (room_u > room) room = room_u;
                        if (!(base < room)) continue;
                        double w = edge(q_next + node * dof, qp, inv_v, dof, base, room);
                        if (!(lp + w < best_l[c]) && !(up + w < best_u[c])) continue;
                        int banned = 0;
                        for (int64_t b = 0; b < nb; ++b)
                            if (ban_to[b0 + b] == node && ban_from[b0 + b] == from) banned = 1;
                        if (banned) continue;
                        if (lp + w < best_l[c]) best_l[c] = lp + w;
                        if (up + w < best_u[c]) {
                            best_u[c] = up + w;
                            arg[c] = from;
                        }
                    }
                }
            }
            /* Every predecessor not scanned lies outside the box |delta_a| <= half[a] and costs at least
             * lmin + beyond, and at least the bound of a half-space it lies in. */
            double outside = INFINITY;
            if (!proved) {
                outside = half_space_bound(r, coord, o_prev, dims, first, left, right, weights, beyond);
                if (lmin + beyond > outside) outside = lmin + beyond;
            }
            for (int c = 0; c < nv; ++c) {
                int64_t node = (int64_t)t * nv + c;
                if (!mask_work[node]) {
                    du_work[node] = dl_work[node] = INFINITY;
                    pred_next[node] = -1;
                    continue;
                }
                double low = best_l[c], rest = outside > rb[c] ? outside : rb[c];
                if (!proved && rest < low) low = rest;
                du_work[node] = best_u[c];
                dl_work[node] = low;
                pred_next[node] = arg[c];
            }
            exact += proved;
        }
        int any = 0;
        for (int64_t node = 0; node < layer; ++node) {
            du[node] = du_work[node];
            dl[node] = dl_work[node];
            if (dl_work[node] < INFINITY) any = 1;
        }
        if (!any) {
            free(marginal);
            free(pairs);
            free(env);
            return 1;
        }
        double *swap = q_prev;
        q_prev = q_next;
        q_next = swap;
    }
    free(marginal);
    free(pairs);
    free(env);
    *exact_out = exact;
    return 0;
}
