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
