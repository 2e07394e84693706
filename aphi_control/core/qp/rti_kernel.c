/* One RTI step of the direct path in one call: the glue between the compiled linearisation and
 * the HPIPM QP that rti.py and controllers.py do in numpy on the other paths.
 *
 * Compiled on first use by aphi_control/core/qp/rti_kernel.py, which documents the buffers, their
 * shapes and the flags.  The library links neither CasADi nor HPIPM: it calls CasADi's generated
 * linearisation and aphi_hpipm_solve (hpipm_direct.c) through the function pointers bound in
 * aphi_rti_data, so one build serves both BLASFEO builds.
 *
 * Every arithmetic expression mirrors its numpy counterpart operation by operation (compiled with
 * -ffp-contract=off: no fused multiply-add), so the two paths agree to the last bit except in the
 * Euler-angle wrap (libm's sin/cos/atan2 against numpy's).  max2/min2 are np.maximum/np.minimum,
 * NaN propagation included.
 */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <stddef.h>
#include <string.h>
#include <time.h>

#define API __attribute__((visibility("default")))

#define APHI_RTI_RESET 1   /* cold start: every stage at x_hat, every control zero */
#define APHI_RTI_UNWRAP 2  /* continue x_hat's Euler angles from the iterate's stage 0 */
#define APHI_RTI_CHECK_P 4 /* refuse a non-finite stage parameter (nothing else is touched) */
#define APHI_RTI_COMMAND 8 /* after an accepted iterate: guarded u_0, next gamma, speeds, shift */
#define APHI_RTI_ALIGN 16  /* quaternion attitude: x_hat's q onto the hemisphere of the iterate's stage 0 */

#define APHI_RTI_ACCEPTED 0
#define APHI_RTI_REJECTED 1 /* QP failed, or the new iterate is non-finite or implausible */
#define APHI_RTI_BAD_PARAMETER 2

#define APHI_RTI_NSTATS 8
#define APHI_QP_FAILED 9 /* QpStatus.FAILED: the linearisation reported an error */

/* CasADi's generated function (casadi_int = long long) and aphi_hpipm_solve, its data opaque. */
typedef int (*aphi_lin_fn)(const double **arg, double **res, long long *iw, double *w, int mem);
typedef int (*aphi_qp_solve_fn)(void *handle, const void *data, double *stats);
/* numpy's CBLAS dgemv, 64-bit integers (numpy_blas.py): y = A x exactly as numpy's A @ x */
typedef void (*aphi_gemv_fn)(int order, int trans, long long m, long long n, double alpha, const double *A,
                             long long lda, const double *x, long long incx, double beta, double *y, long long incy);

/* The one list of fields: the struct, and the layout that rti_kernel.py checks its mirror
 * against, are both generated from it. */
#define APHI_RTI_FIELDS(F)                                                                      \
    F(aphi_lin_fn, lin)                                                                         \
    F(const double **, lin_arg)                                                                 \
    F(double **, lin_res)                                                                       \
    F(long long *, lin_iw)                                                                      \
    F(double *, lin_w)                                                                          \
    F(aphi_qp_solve_fn, qp_solve)                                                               \
    F(void *, qp_handle)                                                                        \
    F(const void *, qp_data)                                                                    \
    F(double *, qp_stats)                                                                       \
    F(int, N)                                                                                   \
    F(int, nx)                                                                                  \
    F(int, nu)                                                                                  \
    F(int, np)                                                                                  \
    F(int, n_extra)                                                                             \
    F(int, eta_offset)                                                                          \
    F(int, gamma_offset)                                                                        \
    F(int, domain_offset)                                                                       \
    F(int, domain_n)                                                                            \
    F(double *, X)                                                                              \
    F(double *, U)                                                                              \
    F(const double *, P)                                                                        \
    F(const double *, phi)                                                                      \
    F(const double *, cost)                                                                     \
    F(double *, x_hat)                                                                          \
    F(double *, b)                                                                              \
    F(double *, r)                                                                              \
    F(double *, lbu)                                                                            \
    F(double *, ubu)                                                                            \
    F(double *, lbx)                                                                            \
    F(double *, ubx)                                                                            \
    F(const double *, dx)                                                                       \
    F(const double *, du)                                                                       \
    F(const double *, domain)                                                                   \
    F(double, input_reg)                                                                        \
    F(double, rate_a)                                                                           \
    F(double, rate_b)                                                                           \
    F(double, rate_c)                                                                           \
    F(double, rate_d)                                                                           \
    F(double, gamma_min)                                                                        \
    F(double, gamma_max)                                                                        \
    F(double, T_s)                                                                              \
    F(double, alpha)                                                                            \
    F(double, thrust_coefficient)                                                               \
    F(double *, u0)                                                                             \
    F(double *, gamma_next)                                                                     \
    F(double *, speed)                                                                          \
    F(double *, X_pred)                                                                         \
    F(double *, U_pred)                                                                         \
    F(int, quaternion)                                                                          \
    F(int, ng)                                                                                  \
    F(int, n_force)                                                                             \
    F(int, kappa_col)                                                                           \
    F(int, push_col)                                                                            \
    F(const int *, g_idx)                                                                       \
    F(const double *, g_sign)                                                                   \
    F(const double *, g_lo)                                                                     \
    F(const double *, g_hi)                                                                     \
    F(double *, lg)                                                                             \
    F(double *, ug)                                                                             \
    F(int, adm)                                                                                 \
    F(int, held)                                                                                \
    F(int, fc_offset)                                                                           \
    F(int, dp_offset)                                                                           \
    F(int, dv_offset)                                                                           \
    F(aphi_gemv_fn, gemv)                                                                       \
    F(const double *, adm_coef)                                                                 \
    F(double *, adm_state)                                                                      \
    F(const double *, R_S)                                                                      \
    F(const double *, P_normal)                                                                 \
    F(const double *, held_G1)                                                                  \
    F(const double *, held_normal)                                                              \
    F(double *, f_held)

#define APHI_MEMBER(type, name) type name;
typedef struct {
    APHI_RTI_FIELDS(APHI_MEMBER)
} aphi_rti_data;

#define APHI_NAME(type, name) #name ","
#define APHI_OFFSET(type, name) offsetof(aphi_rti_data, name),
static const size_t field_offsets[] = {APHI_RTI_FIELDS(APHI_OFFSET)};

/* "name,name,...,": the field order */
API const char *aphi_rti_fields(void) { return APHI_RTI_FIELDS(APHI_NAME); }

/* offsets[i] of field i (n of them); returns sizeof(aphi_rti_data) */
API size_t aphi_rti_layout(size_t *offsets, int n)
{
    int count = (int)(sizeof field_offsets / sizeof field_offsets[0]);
    for (int i = 0; i < n && i < count; i++)
        offsets[i] = field_offsets[i];
    return sizeof(aphi_rti_data);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double max2(double a, double b) { return (a >= b || isnan(a)) ? a : b; }
static double min2(double a, double b) { return (a <= b || isnan(a)) ? a : b; }

static int all_finite(const double *v, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

/* 1 if x_hat and the n_extra values after it (the measured contact force) are all finite */
API int aphi_rti_inputs_finite(const aphi_rti_data *d) { return all_finite(d->x_hat, d->nx + d->n_extra); }

/* Python's max(a, b) and min(a, b) of two floats: a unless b is strictly greater / smaller */
static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

/* y (3,) = A x for a C-contiguous (3, n) A, through numpy's own dgemv: numpy's A @ x to the bit */
static void matvec3(const aphi_rti_data *d, const double *A, int n, const double *x, double *y)
{
    y[0] = y[1] = y[2] = 0.0;
    d->gemv(102, 112, n, 3, 1.0, A, n, x, 1, 0.0, y, 1); /* CblasColMajor, CblasTrans */
}

/* R' v (3,) of x_hat's attitude (held_force.py, _euler_matrix_row_dot / _quat_matrix_row_dot) */
static void world_in_body(const aphi_rti_data *d, const double *v, double *n)
{
    const double *e = d->x_hat + d->eta_offset;
    double vx = v[0], vy = v[1], vz = v[2];
    if (d->quaternion) {
        double w = e[0], x = e[1], y = e[2], z = e[3];
        n[0] = (1.0 - 2.0 * (y * y + z * z)) * vx + 2.0 * (x * y + w * z) * vy + 2.0 * (x * z - w * y) * vz;
        n[1] = 2.0 * (x * y - w * z) * vx + (1.0 - 2.0 * (x * x + z * z)) * vy + 2.0 * (y * z + w * x) * vz;
        n[2] = 2.0 * (x * z + w * y) * vx + 2.0 * (y * z - w * x) * vy + (1.0 - 2.0 * (x * x + y * y)) * vz;
        return;
    }
    double cr = cos(e[0]), sr = sin(e[0]), cp = cos(e[1]), sp = sin(e[1]), cy = cos(e[2]), sy = sin(e[2]);
    double a = cy * vx + sy * vy;
    n[0] = cp * a - sp * vz;
    n[1] = sr * sp * a + cr * (cy * vy - sy * vx) + sr * cp * vz;
    n[2] = cr * sp * a - sr * (cy * vy - sy * vx) + cr * cp * vz;
}

/* The held contact force (held_force.py, HeldForce.__call__) of the measured one in extra: its
 * normal push limited to f_push = y_S . (R G_1 gamma) + the gravity push, when it pushes. */
static void held_force(const aphi_rti_data *d, double *f)
{
    memcpy(f, d->x_hat + d->nx, 3 * sizeof(double));
    double pushed = -f[1];
    if (pushed > 0.0) {
        double n[3], g[3];
        world_in_body(d, d->held_normal, n);
        matvec3(d, d->held_G1, d->nu, d->x_hat + d->gamma_offset, g);
        double push = n[0] * g[0] + n[1] * g[1] + n[2] * g[2] + d->held_normal[3];
        f[1] = -py_min(pushed, py_max(push, 0.0));
    }
}

/* x_hat's admittance state, then the state advanced by T_s on R_S f (admittance.py,
 * Admittance.update: exact ZOH per axis, held if R_S f is not finite); state rows dp, dv, da. */
static void admittance_update(const aphi_rti_data *d, const double *f)
{
    double *dp = d->adm_state, *dv = d->adm_state + 3, *da = d->adm_state + 6, fw[3];
    memcpy(d->x_hat + d->dp_offset, dp, 3 * sizeof(double));
    memcpy(d->x_hat + d->dv_offset, dv, 3 * sizeof(double));
    matvec3(d, d->R_S, 3, f, fw);
    if (!all_finite(fw, 3))
        return;
    for (int i = 0; i < 3; i++) {
        const double *c = d->adm_coef + 9 * i; /* p00, p01, g0, p10, p11, g1, D, K, M */
        double z0 = dp[i], z1 = dv[i];
        double p = c[0] * z0 + c[1] * z1 + c[2] * fw[i];
        double v = c[3] * z0 + c[4] * z1 + c[5] * fw[i];
        dp[i] = p;
        dv[i] = v;
        da[i] = (fw[i] - c[6] * v - c[7] * p) / c[8];
    }
}

/* The predictive admittance's part of the state fill (controllers.py, _fill_state after gamma),
 * when bound (adm): the contact force (held or measured) into f_held, the admittance state into
 * x_hat and advanced, x_hat's f_c (P_normal f with contact_force_state 'normal'); then
 * aphi_rti_inputs_finite. */
API int aphi_rti_prepare(const aphi_rti_data *d)
{
    if (d->adm) {
        double *f = d->f_held;
        if (d->held)
            held_force(d, f);
        else
            memcpy(f, d->x_hat + d->nx, 3 * sizeof(double));
        admittance_update(d, f);
        if (d->P_normal)
            matvec3(d, d->P_normal, 3, f, d->x_hat + d->fc_offset);
        else
            memcpy(d->x_hat + d->fc_offset, f, 3 * sizeof(double));
    }
    return aphi_rti_inputs_finite(d);
}

/* The force floor of row 0 (InteractionConstraints.floor): with push_col >= 0 (the hybrid), the
 * push the task asks for now, f_r,n = -P[0, push_col], caps it, min(lo, f_r,n), and a floor <= 0 is
 * none (-inf); else lo itself. */
static double force_floor(const aphi_rti_data *d)
{
    double lo = d->g_lo[0];
    if (d->push_col < 0 || d->n_force == 0 || !isfinite(lo))
        return lo;
    double push = -d->P[d->push_col];
    double f = push < lo ? push : lo;
    return f > 0.0 ? f : -INFINITY;
}

/* The soft interaction constraints' bounds at the linearisation point (interaction_constraints.py,
 * InteractionConstraints.fill): on stages 1..N-1 val = X_k[idx] sign, lg = lo - val (row 0: the
 * force floor), ug = hi - val, the force rows (the first n_force) off (+-inf) where the stage's
 * kappa P[k, kappa_col] < 1/2; stage 0 unconstrained. */
static void fill_constraints(const aphi_rti_data *d)
{
    const int N = d->N, nx = d->nx, ng = d->ng;
    const double floor0 = force_floor(d); /* row 0's lower bound (g_lo[0] itself without a force row) */
    for (int i = 0; i < ng; i++) {
        d->lg[i] = -INFINITY;
        d->ug[i] = INFINITY;
    }
    for (int k = 1; k < N; k++) {
        const double *x = d->X + k * nx;
        int off = d->P[k * d->np + d->kappa_col] < 0.5;
        for (int i = 0; i < ng; i++) {
            double val = x[d->g_idx[i]] * d->g_sign[i];
            if (off && i < d->n_force) {
                d->lg[k * ng + i] = -INFINITY;
                d->ug[k * ng + i] = INFINITY;
            } else {
                d->lg[k * ng + i] = (i == 0 ? floor0 : d->g_lo[i]) - val;
                d->ug[k * ng + i] = d->g_hi[i] - val;
            }
        }
    }
}

/* Every stage's quaternion X[k, eta_offset:+4] back to unit norm (quaternion.py, RowNormaliser:
 * the sum of squares in numpy's einsum order (q0^2 + q2^2) + (q1^2 + q3^2), checked by the twin
 * test), then divided by its root. */
static void normalise_quaternions(const aphi_rti_data *d)
{
    for (int k = 0; k <= d->N; k++) {
        double *q = d->X + k * d->nx + d->eta_offset;
        double norm = sqrt((q[0] * q[0] + q[2] * q[2]) + (q[1] * q[1] + q[3] * q[3]));
        for (int i = 0; i < 4; i++)
            q[i] = q[i] / norm;
    }
}

/* x_hat's q onto the hemisphere of the iterate's stage 0 (quaternion.py, align_sign) */
static void align_quaternion(const aphi_rti_data *d)
{
    double *q = d->x_hat + d->eta_offset;
    const double *p = d->X + d->eta_offset;
    if (q[0] * p[0] + q[1] * p[1] + q[2] * p[2] + q[3] * p[3] < 0.0)
        for (int i = 0; i < 4; i++)
            q[i] = -q[i];
}

/* The QP vectors of the delta form (rti.py, RtiSolver._iterate_numpy): b = phi - X[1:], r = reg U,
 * thrust-rate box at each stage's gamma, thrust box at stages 1..N. */
static void fill_qp(const aphi_rti_data *d)
{
    const int N = d->N, nx = d->nx, nu = d->nu, go = d->gamma_offset;
    const double *X = d->X, *U = d->U;
    for (int i = 0; i < N * nx; i++)
        d->b[i] = d->phi[i] - X[nx + i];
    for (int i = 0; i < N * nu; i++)
        d->r[i] = U[i] * d->input_reg;
    for (int k = 0; k < N; k++) {
        const double *g = X + k * nx + go, *gn = X + (k + 1) * nx + go;
        for (int i = 0; i < nu; i++) {
            double root = sqrt(g[i]), u = U[k * nu + i];
            d->ubu[k * nu + i] = (root * d->rate_a - d->rate_b * g[i]) - u;
            d->lbu[k * nu + i] = (root * -d->rate_c - d->rate_d * g[i]) - u;
            d->lbx[k * nu + i] = d->gamma_min - gn[i];
            d->ubx[k * nu + i] = d->gamma_max - gn[i];
        }
    }
    if (d->ng > 0)
        fill_constraints(d);
}

/* 1 if X + dx is finite and inside the plausible domain and U + du is finite */
static int acceptable(const aphi_rti_data *d)
{
    const int N = d->N, nx = d->nx, lo = d->domain_offset, hi = d->domain_offset + d->domain_n;
    if (!all_finite(d->du, N * d->nu))
        return 0;
    for (int k = 0; k <= N; k++) {
        const double *x = d->X + k * nx, *dx = d->dx + k * nx;
        for (int i = 0; i < nx; i++) {
            double v = x[i] + dx[i];
            if (!isfinite(v) || (i >= lo && i < hi && !(fabs(v) <= d->domain[i - lo])))
                return 0;
        }
    }
    return 1;
}

/* u_0 inside the exact bounds at the current gamma (controllers.py, _exact_bounds/_guard), the next
 * gamma and rotor speeds (_finish); returns the largest violation before clipping. */
static double command(const aphi_rti_data *d)
{
    const double inv_T_s = 1.0 / d->T_s;
    const double *gamma = d->x_hat + d->gamma_offset;
    double excess = -INFINITY;
    for (int i = 0; i < d->nu; i++) {
        double g = gamma[i], root = sqrt(g), u = d->U[i];
        double lo = max2(-(d->rate_c * root + d->rate_d * g), (d->gamma_min - g) * inv_T_s);
        double hi = min2(d->rate_a * root - d->rate_b * g, (d->gamma_max - g) * inv_T_s);
        hi = max2(hi, lo);
        excess = max2(excess, max2(lo - u, u - hi));
        double u0 = min2(max2(u, lo), hi);
        double next = min2(max2(g + d->T_s * u0, d->gamma_min), d->gamma_max);
        d->u0[i] = u0;
        d->gamma_next[i] = next;
        d->speed[i] = sqrt(next / d->thrust_coefficient);
    }
    return excess;
}

/* rows[k] += alpha (rows[k+1] - rows[k]), k = 0..n-2 (rti.py, RtiSolver.shift) */
static void shift_rows(double *rows, int n, int width, double alpha)
{
    for (int k = 0; k + 1 < n; k++)
        for (int i = 0; i < width; i++)
            rows[k * width + i] += alpha * (rows[(k + 1) * width + i] - rows[k * width + i]);
}

/* stats[0] return code, [1] QP status (-1: not run), [2] QP iterations, [3] linearisation time
 * (s), [4] QP time (s), [5] cost at the linearisation point, [6] largest violation of u_0's exact
 * bounds before clipping (COMMAND only, else -inf), [7] time of the whole call (s). */
API int aphi_rti_step(const aphi_rti_data *d, int flags, double *stats)
{
    double t0 = now_s();
    const int N = d->N, nx = d->nx, nu = d->nu;
    double *X = d->X, *U = d->U, *x = d->x_hat;
    stats[0] = APHI_RTI_BAD_PARAMETER;
    stats[1] = -1.0;
    for (int i = 2; i < APHI_RTI_NSTATS; i++)
        stats[i] = 0.0;
    stats[5] = NAN;
    stats[6] = -INFINITY;
    if ((flags & APHI_RTI_CHECK_P) && !all_finite(d->P, (N + 1) * d->np)) {
        stats[7] = now_s() - t0;
        return APHI_RTI_BAD_PARAMETER;
    }
    if (flags & APHI_RTI_RESET) {
        for (int k = 0; k <= N; k++)
            memcpy(X + k * nx, x, sizeof(double) * (size_t)nx);
        memset(U, 0, sizeof(double) * (size_t)(N * nu));
    } else if (flags & APHI_RTI_ALIGN) {
        align_quaternion(d);
    } else if (flags & APHI_RTI_UNWRAP) {
        for (int i = d->eta_offset; i < d->eta_offset + 3; i++) {
            double e = x[i] - X[i];
            x[i] = X[i] + atan2(sin(e), cos(e));
        }
    }

    double t1 = now_s();
    memcpy(X, x, sizeof(double) * (size_t)nx);
    int lin_failed = d->lin(d->lin_arg, d->lin_res, d->lin_iw, d->lin_w, 0) != 0;
    double t2 = now_s();
    int status = APHI_QP_FAILED;
    double t3 = t2, t4 = t2;
    if (!lin_failed) {
        fill_qp(d);
        t3 = now_s();
        status = d->qp_solve(d->qp_handle, d->qp_data, d->qp_stats);
        t4 = now_s();
    }
    int code = status == 0 && acceptable(d) ? APHI_RTI_ACCEPTED : APHI_RTI_REJECTED;
    if (code == APHI_RTI_ACCEPTED) {
        for (int i = 0; i < (N + 1) * nx; i++)
            X[i] += d->dx[i];
        for (int i = 0; i < N * nu; i++)
            U[i] += d->du[i];
        if (flags & APHI_RTI_COMMAND) {
            stats[6] = command(d);
            memcpy(d->X_pred, X, sizeof(double) * (size_t)((N + 1) * nx));
            memcpy(d->U_pred, U, sizeof(double) * (size_t)(N * nu));
            if (d->alpha > 0.0) {
                shift_rows(X, N + 1, nx, d->alpha);
                shift_rows(U, N, nu, d->alpha);
            }
            if (d->quaternion)
                normalise_quaternions(d);
        }
    }
    stats[0] = code;
    stats[1] = status;
    stats[2] = lin_failed ? 0.0 : d->qp_stats[1];
    stats[3] = t2 - t1;
    stats[4] = t4 - t3;
    stats[5] = d->cost[0];
    stats[7] = now_s() - t0;
    return code;
}
