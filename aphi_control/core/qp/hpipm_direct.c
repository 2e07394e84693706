/* Direct call of HPIPM's OCP QP interior-point solver on a preallocated workspace.
 *
 * Compiled on first use by aphi_control/core/qp/hpipm_direct.py (see its docstring for the
 * problem form, the two supported HPIPM builds and their API differences).  Only HPIPM's
 * public fine-grained setters/getters are used, which are identical in both builds.
 *
 * Data layout: every matrix arrives row-major (numpy C order), HPIPM's setters take
 * column-major, so A, B, S, C, D are transposed into a scratch buffer before being set.
 * Q and R are symmetric (row-major == column-major).  x0 is eliminated: stage 0 has nx = 0,
 * b0 <- A0 x0 + b0, r0 <- r0 + S0 x0, [lg0, ug0] <- [lg0, ug0] - C0 x0.  Infinite bounds are
 * switched off through HPIPM's bound masks (value 0, mask 0).
 */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <blasfeo_d_aux.h>
#include <blasfeo_target.h>
#include <hpipm_common.h>
#include <hpipm_d_ocp_qp.h>
#include <hpipm_d_ocp_qp_dim.h>
#include <hpipm_d_ocp_qp_ipm.h>
#include <hpipm_d_ocp_qp_sol.h>

#define API __attribute__((visibility("default")))

#define APHI_STATUS_BAD_BOUNDS 10 /* some lower bound above its upper bound: IPM not run */
#define APHI_STATUS_NAN 3         /* = HPIPM NAN_SOL: non-finite numbers in the solution */
#define APHI_NSTATS 8

/* Pointers to the caller's arrays (shapes in hpipm_direct.py / ocp_qp.py), bound once. */
typedef struct {
    const double *A, *B, *b, *Q, *S, *R, *q, *r, *x0;
    const double *lbu, *ubu, *lbx, *ubx, *C, *D, *lg, *ug;
    double *x, *u, *pi;
    /* soft general constraints (NULL unless created with soft = 1): penalties in, slacks out, (N, ng) */
    const double *Zl, *Zu, *zl, *zu;
    double *sl, *su;
} aphi_qp_data;

typedef struct {
    int N, nx, nu, nbx, ng, warm_start, reset_warm_start, multipliers, soft, screen;
    int *idxbx, *idxbu;
    struct d_ocp_qp_dim *dim;
    struct d_ocp_qp *qp;
    struct d_ocp_qp_sol *sol;
    struct d_ocp_qp_ipm_arg *arg;
    struct d_ocp_qp_ipm_ws *ws;
    void *block[5];
    double *mat;  /* scratch for one transposed matrix */
    double *vec;  /* scratch: nx + 4*(nu+nbx) + 4*ng */
    double *g0;   /* scratch: C0 x0 and the shifted stage-0 bounds, 3*ng */
    int *idxs;    /* soft: the slacked constraints of a stage (indices into [bu, bx, g]), ng */
    double *mask_save; /* screen: every stage's constraint masks while the unconstrained QP is solved */
} aphi_hpipm;

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* One 64-byte aligned block: the struct first, then its HPIPM memory. */
static void *alloc_block(size_t strsize, size_t memsize, void **mem)
{
    size_t head = (strsize + 63) / 64 * 64;
    void *block = NULL;
    if (posix_memalign(&block, 64, head + memsize + 64) != 0)
        return NULL;
    memset(block, 0, head + memsize + 64);
    *mem = (char *)block + head;
    return block;
}

/* dst (m x n column-major) = src (m x n row-major) */
static void rowmaj_to_colmaj(int m, int n, const double *src, double *dst)
{
    for (int i = 0; i < m; i++)
        for (int j = 0; j < n; j++)
            dst[i + j * m] = src[i * n + j];
}

/* M' of a row-major M (n x m: m columns) into rows ai.. of the panel-major sB: HPIPM's setters
 * d_ocp_qp_set_A/B/S pack the transpose of a column-major M, which is the row-major buffer itself,
 * so this is the same copy without the two transpositions (ours to column-major, theirs back). */
static void pack_transposed(int m, int n, const double *M, struct blasfeo_dmat *sB, int ai)
{
    blasfeo_pack_dmat(m, n, (double *)M, m, sB, ai, 0);
}

/* y = b + M x, M (m x n) row-major */
static void affine(int m, int n, const double *M, const double *x, const double *b, double *y)
{
    for (int i = 0; i < m; i++) {
        double s = b ? b[i] : 0.0;
        const double *row = M + (size_t)i * n;
        for (int j = 0; j < n; j++)
            s += row[j] * x[j];
        y[i] = s;
    }
}

/* Finite bounds pass through with mask 1; infinite ones become 0 with mask 0.  NaN passes
 * through (mask 1) so that HPIPM reports it instead of silently dropping the bound. */
static void masked(int n, const double *v, double *out, double *mask)
{
    for (int i = 0; i < n; i++) {
        int fin = isfinite(v[i]) || isnan(v[i]);
        out[i] = fin ? v[i] : 0.0;
        mask[i] = fin ? 1.0 : 0.0;
    }
}

static int bounds_ordered(int n, const double *lb, const double *ub)
{
    for (int i = 0; i < n; i++)
        if (lb[i] > ub[i])
            return 0;
    return 1;
}

API const char *aphi_hpipm_info(void)
{
    return "blasfeo_target="
#if defined(TARGET_X64_INTEL_SKYLAKE_X)
           "X64_INTEL_SKYLAKE_X"
#elif defined(TARGET_X64_INTEL_HASWELL)
           "X64_INTEL_HASWELL"
#elif defined(TARGET_X64_INTEL_SANDY_BRIDGE)
           "X64_INTEL_SANDY_BRIDGE"
#elif defined(TARGET_GENERIC)
           "GENERIC"
#else
           "other"
#endif
           " hpipm_api="
#if defined(__has_include)
#if __has_include(<hpipm_d_ocp_qp_seed.h>)
           "new(dim_set_all:ns,set_all:idxs_rev)"
#else
           "old(dim_set_all:nsbx/nsbu/nsg,set_all:no_idxs_rev)"
#endif
#else
           "unknown"
#endif
        ;
}

API void aphi_hpipm_destroy(void *handle)
{
    aphi_hpipm *h = handle;
    if (!h)
        return;
    for (int i = 0; i < 5; i++)
        free(h->block[i]);
    free(h->idxbx);
    free(h->idxbu);
    free(h->mat);
    free(h->vec);
    free(h->g0);
    free(h->idxs);
    free(h->mask_save);
    free(h);
}

/* Number of soft constraints of a stage: the old API (acados wheel) counts soft general
 * constraints in nsg, the new one (casadi 3.8.2) has one ns (docs/SOLVER.md). */
static void set_soft_dim(int k, int ns, struct d_ocp_qp_dim *dim)
{
#if defined(__has_include)
#if __has_include(<hpipm_d_ocp_qp_seed.h>)
    d_ocp_qp_dim_set_ns(k, ns, dim);
#else
    d_ocp_qp_dim_set_nsg(k, ns, dim);
#endif
#else
    d_ocp_qp_dim_set_ns(k, ns, dim);
#endif
}

/* Slack bounds s >= 0 on every soft constraint of stage k (ns of them). */
static void set_slack_bounds(aphi_hpipm *h, int k, int ns)
{
    double *zero = h->vec, *one = h->vec + ns;
    for (int i = 0; i < ns; i++) {
        zero[i] = 0.0;
        one[i] = 1.0;
    }
    d_ocp_qp_set_lls(k, zero, h->qp);
    d_ocp_qp_set_lus(k, zero, h->qp);
    d_ocp_qp_set_lls_mask(k, one, h->qp);
    d_ocp_qp_set_lus_mask(k, one, h->qp);
}

/* mode: 0 speed_abs, 1 speed, 2 balance, 3 robust (enum hpipm_mode).  multipliers = 0: pi is
 * not copied out (the solution's pi is NaN) and, in speed_abs mode (HPIPM's absolute
 * formulation, the only one where comp_dual_sol_eq is optional: the other modes need it to
 * converge, measured), not computed either: about 12 % of the IPM at N = 10, nx = 21.
 * warm_start: 0 cold, 1 the previous solution's primal iterate, 2 its primal and dual iterate
 * (HPIPM clips its t, lam to >= 0.1; never after a failed solve).  Returns NULL on bad arguments
 * or allocation failure. */
API void *aphi_hpipm_create(int N, int nx, int nu, int nbx, const int *idxbx, int ng, int mode,
                            int iter_max, double tol, int warm_start, int multipliers, int soft, int screen)
{
    if (N < 1 || nx < 1 || nu < 1 || nbx < 0 || nbx > nx || ng < 0 || mode < 0 || mode > 3 ||
        iter_max < 1 || !(tol > 0.0) || (soft && ng == 0) || warm_start < 0 || warm_start > 2)
        return NULL;
    for (int i = 0; i < nbx; i++)
        if (idxbx[i] < 0 || idxbx[i] >= nx)
            return NULL;
    aphi_hpipm *h = calloc(1, sizeof(aphi_hpipm));
    if (!h)
        return NULL;
    h->N = N;
    h->nx = nx;
    h->nu = nu;
    h->nbx = nbx;
    h->ng = ng;
    h->warm_start = warm_start;
    h->multipliers = multipliers ? 1 : 0;
    h->soft = soft ? 1 : 0;
    h->screen = screen ? 1 : 0;
    int nmat = nx * nx;
    if (nx * nu > nmat) nmat = nx * nu;
    if (ng * nx > nmat) nmat = ng * nx;
    if (ng * nu > nmat) nmat = ng * nu;
    h->mat = malloc(sizeof(double) * (size_t)nmat);
    h->vec = malloc(sizeof(double) * (size_t)(nx + 4 * (nu + nbx) + 4 * ng + 1));
    h->g0 = malloc(sizeof(double) * (size_t)(3 * ng + 1));
    h->idxbx = malloc(sizeof(int) * (size_t)(nbx + 1));
    h->idxbu = malloc(sizeof(int) * (size_t)nu);
    h->idxs = malloc(sizeof(int) * (size_t)(ng + 1));
    h->mask_save = malloc(sizeof(double) * (size_t)((N + 1) * 2 * (nu + nbx + 2 * ng) + 1));
    if (!h->mat || !h->vec || !h->g0 || !h->idxbx || !h->idxbu || !h->idxs || !h->mask_save) {
        aphi_hpipm_destroy(h);
        return NULL;
    }
    for (int i = 0; i < nbx; i++)
        h->idxbx[i] = idxbx[i];
    for (int i = 0; i < nu; i++)
        h->idxbu[i] = i;

    void *mem;
    h->block[0] = alloc_block(d_ocp_qp_dim_strsize(), d_ocp_qp_dim_memsize(N), &mem);
    if (!h->block[0]) goto fail;
    h->dim = h->block[0];
    d_ocp_qp_dim_create(N, h->dim, mem);
    for (int k = 0; k <= N; k++) {
        int nxk = k == 0 ? 0 : nx, nuk = k == N ? 0 : nu;
        d_ocp_qp_dim_set_nx(k, nxk, h->dim);
        d_ocp_qp_dim_set_nu(k, nuk, h->dim);
        d_ocp_qp_dim_set_nbu(k, nuk, h->dim);
        d_ocp_qp_dim_set_nbx(k, k == 0 ? 0 : nbx, h->dim);
        d_ocp_qp_dim_set_ng(k, k == N ? 0 : ng, h->dim);
        if (h->soft)
            set_soft_dim(k, k == N ? 0 : ng, h->dim);
    }

    h->block[1] = alloc_block(d_ocp_qp_strsize(), d_ocp_qp_memsize(h->dim), &mem);
    if (!h->block[1]) goto fail;
    h->qp = h->block[1];
    d_ocp_qp_create(h->dim, h->qp, mem);
    for (int k = 0; k <= N; k++) {
        if (k < N)
            d_ocp_qp_set_idxbu(k, h->idxbu, h->qp);
        if (k > 0)
            d_ocp_qp_set_idxbx(k, h->idxbx, h->qp);
        if (h->soft && k < N) { /* every general row softened: after the nu (+ nbx) boxes */
            int nb = nu + (k == 0 ? 0 : nbx);
            for (int i = 0; i < ng; i++)
                h->idxs[i] = nb + i;
            d_ocp_qp_set_idxs(k, h->idxs, h->qp);
            set_slack_bounds(h, k, ng);
        }
    }

    h->block[2] = alloc_block(d_ocp_qp_sol_strsize(), d_ocp_qp_sol_memsize(h->dim), &mem);
    if (!h->block[2]) goto fail;
    h->sol = h->block[2];
    d_ocp_qp_sol_create(h->dim, h->sol, mem);

    h->block[3] = alloc_block(d_ocp_qp_ipm_arg_strsize(), d_ocp_qp_ipm_arg_memsize(h->dim), &mem);
    if (!h->block[3]) goto fail;
    h->arg = h->block[3];
    d_ocp_qp_ipm_arg_create(h->dim, h->arg, mem);
    d_ocp_qp_ipm_arg_set_default((enum hpipm_mode)mode, h->arg);
    d_ocp_qp_ipm_arg_set_iter_max(&iter_max, h->arg);
    h->arg->stat_max = iter_max; /* the workspace keeps statistics of every iteration */
    d_ocp_qp_ipm_arg_set_tol_stat(&tol, h->arg);
    d_ocp_qp_ipm_arg_set_tol_eq(&tol, h->arg);
    d_ocp_qp_ipm_arg_set_tol_ineq(&tol, h->arg);
    d_ocp_qp_ipm_arg_set_tol_comp(&tol, h->arg);
    d_ocp_qp_ipm_arg_set_warm_start(&h->warm_start, h->arg);
    int dual = h->multipliers || mode != 0; /* speed_abs computes pi only if asked */
    d_ocp_qp_ipm_arg_set_comp_dual_sol_eq(&dual, h->arg);

    h->block[4] = alloc_block(d_ocp_qp_ipm_ws_strsize(),
                              d_ocp_qp_ipm_ws_memsize(h->dim, h->arg), &mem);
    if (!h->block[4]) goto fail;
    h->ws = h->block[4];
    d_ocp_qp_ipm_ws_create(h->dim, h->arg, h->ws, mem);
    h->reset_warm_start = 1; /* nothing to warm start from yet */
    return h;
fail:
    aphi_hpipm_destroy(h);
    return NULL;
}

static void set_box(aphi_hpipm *h, int k, const double *lbu, const double *ubu, const double *lbx,
                    const double *ubx)
{
    int nu = lbu ? h->nu : 0, nbx = lbx ? h->nbx : 0, nb = nu + nbx;
    if (nb == 0)
        return;
    double *lb = h->vec + h->nx, *ub = lb + nb, *lbm = ub + nb, *ubm = lbm + nb;
    if (nu) {
        masked(nu, lbu, lb, lbm);
        masked(nu, ubu, ub, ubm);
    }
    if (nbx) {
        masked(nbx, lbx, lb + nu, lbm + nu);
        masked(nbx, ubx, ub + nu, ubm + nu);
    }
    d_ocp_qp_set_lb(k, lb, h->qp);
    d_ocp_qp_set_ub(k, ub, h->qp);
    d_ocp_qp_set_lb_mask(k, lbm, h->qp);
    d_ocp_qp_set_ub_mask(k, ubm, h->qp);
}

static void set_general(aphi_hpipm *h, int k, const double *lg, const double *ug)
{
    int ng = h->ng;
    double *l = h->vec + h->nx + 4 * (h->nu + h->nbx), *u = l + ng, *lm = u + ng, *um = lm + ng;
    masked(ng, lg, l, lm);
    masked(ng, ug, u, um);
    d_ocp_qp_set_lg(k, l, h->qp);
    d_ocp_qp_set_ug(k, u, h->qp);
    d_ocp_qp_set_lg_mask(k, lm, h->qp);
    d_ocp_qp_set_ug_mask(k, um, h->qp);
}

static void fill_nan(aphi_hpipm *h, const aphi_qp_data *d)
{
    int N = h->N, nx = h->nx, nu = h->nu;
    for (int i = 0; i < nx; i++)
        d->x[i] = d->x0[i];
    for (int i = nx; i < (N + 1) * nx; i++)
        d->x[i] = NAN;
    for (int i = 0; i < N * nu; i++)
        d->u[i] = NAN;
    for (int i = 0; i < N * nx; i++)
        d->pi[i] = NAN;
}

/* Length of stage k's constraint mask: [lb, lg, ub, ug, ls, us] */
static int mask_length(const aphi_hpipm *h, int k)
{
    int nb = (k < h->N ? h->nu : 0) + (k > 0 ? h->nbx : 0), ng = k < h->N ? h->ng : 0;
    return 2 * (nb + ng + (h->soft ? ng : 0));
}

/* 1 if u, x[idxbx] and C x + D u of the solution in d are inside every bound (an infinite bound
 * always holds, a NaN bound never) */
static int feasible(aphi_hpipm *h, const aphi_qp_data *d)
{
    const int N = h->N, nx = h->nx, nu = h->nu, nbx = h->nbx, ng = h->ng;
    for (int i = 0; i < N * nu; i++)
        if (!(d->u[i] >= d->lbu[i] && d->u[i] <= d->ubu[i]))
            return 0;
    for (int k = 1; k <= N; k++)
        for (int i = 0; i < nbx; i++) {
            double v = d->x[k * nx + h->idxbx[i]];
            if (!(v >= d->lbx[(k - 1) * nbx + i] && v <= d->ubx[(k - 1) * nbx + i]))
                return 0;
        }
    double *g = h->g0, *gu = g + ng;
    for (int k = 0; k < N && ng > 0; k++) {
        affine(ng, nx, d->C + (size_t)k * ng * nx, d->x + k * nx, NULL, g);
        affine(ng, nu, d->D + (size_t)k * ng * nu, d->u + k * nu, g, gu);
        for (int i = 0; i < ng; i++)
            if (!(gu[i] >= d->lg[k * ng + i] && gu[i] <= d->ug[k * ng + i]))
                return 0;
    }
    return 1;
}

/* x (x0 at stage 0), u and, if kept, pi of HPIPM's solution into d */
static void copy_solution(aphi_hpipm *h, const aphi_qp_data *d)
{
    const int N = h->N, nx = h->nx, nu = h->nu;
    for (int i = 0; i < nx; i++)
        d->x[i] = d->x0[i];
    for (int k = 1; k <= N; k++)
        d_ocp_qp_sol_get_x(k, h->sol, d->x + k * nx);
    for (int k = 0; k < N; k++)
        d_ocp_qp_sol_get_u(k, h->sol, d->u + k * nu);
    if (h->multipliers)
        for (int k = 0; k < N; k++)
            d_ocp_qp_sol_get_pi(k, h->sol, d->pi + k * nx);
    else
        for (int i = 0; i < N * nx; i++)
            d->pi[i] = NAN;
}

/* screen: the packed QP with every inequality switched off (all masks 0: HPIPM's unconstrained
 * path, one Riccati factorisation and solve instead of the IPM's one per iteration).  If that
 * solution is finite and inside every bound and general row, it is the constrained QP's optimum
 * (every multiplier zero; soft rows: their slacks zero) and 1 is returned with x, u (and pi) in d;
 * else 0 (the caller runs the IPM).  The masks are restored either way. */
static int solve_screened(aphi_hpipm *h, const aphi_qp_data *d)
{
    size_t off = 0;
    for (int k = 0; k <= h->N; k++) {
        size_t n = (size_t)mask_length(h, k);
        memcpy(h->mask_save + off, h->qp->d_mask[k].pa, n * sizeof(double));
        memset(h->qp->d_mask[k].pa, 0, n * sizeof(double));
        off += n;
    }
    d_ocp_qp_ipm_solve(h->qp, h->sol, h->arg, h->ws);
    off = 0;
    for (int k = 0; k <= h->N; k++) {
        size_t n = (size_t)mask_length(h, k);
        memcpy(h->qp->d_mask[k].pa, h->mask_save + off, n * sizeof(double));
        off += n;
    }
    int status = -1;
    d_ocp_qp_ipm_get_status(h->ws, &status);
    if (status != 0)
        return 0;
    copy_solution(h, d);
    for (int i = 0; i < (h->N + 1) * h->nx; i++)
        if (!isfinite(d->x[i]))
            return 0;
    for (int i = 0; i < h->N * h->nu; i++)
        if (!isfinite(d->u[i]))
            return 0;
    return feasible(h, d);
}

/* stats[0] status (0 solved, 1 max iter, 2 min step, 3 NaN, 4 inconsistent eq, 10 lb > ub),
 * [1] iterations, [2] time packing data (s), [3] time in the IPM (s), [4..7] max residuals
 * (stationarity, equality, inequality, complementarity).  Returns the status. */
API int aphi_hpipm_solve(void *handle, const aphi_qp_data *d, double *stats)
{
    aphi_hpipm *h = handle;
    const int N = h->N, nx = h->nx, nu = h->nu, nbx = h->nbx, ng = h->ng;
    const size_t sA = (size_t)nx * nx, sB = (size_t)nx * nu, sS = (size_t)nu * nx,
                 sR = (size_t)nu * nu, sC = (size_t)ng * nx, sD = (size_t)ng * nu;
    double t0 = now_s();
    for (int i = 0; i < APHI_NSTATS; i++)
        stats[i] = 0.0;

    int ok = bounds_ordered(N * nu, d->lbu, d->ubu) && bounds_ordered(N * nbx, d->lbx, d->ubx) &&
             bounds_ordered(N * ng, d->lg, d->ug);
    if (!ok) {
        fill_nan(h, d);
        stats[0] = APHI_STATUS_BAD_BOUNDS;
        stats[2] = now_s() - t0;
        return APHI_STATUS_BAD_BOUNDS;
    }

    double *mat = h->mat, *vec = h->vec;
    struct d_ocp_qp *qp = h->qp;
    for (int k = 0; k < N; k++) {
        const double *A = d->A + k * sA, *B = d->B + k * sB, *b = d->b + k * nx;
        const double *S = d->S + k * sS, *r = d->r + k * nu;
        pack_transposed(nu, nx, B, qp->BAbt + k, 0); /* = d_ocp_qp_set_B of B's column-major copy */
        d_ocp_qp_set_R(k, (double *)(d->R + k * sR), qp);
        if (k == 0) {
            affine(nx, nx, A, d->x0, b, vec);
            d_ocp_qp_set_b(0, vec, qp);
            affine(nu, nx, S, d->x0, r, vec);
            d_ocp_qp_set_r(0, vec, qp);
        } else {
            pack_transposed(nx, nx, A, qp->BAbt + k, nu); /* = d_ocp_qp_set_A */
            d_ocp_qp_set_b(k, (double *)b, qp);
            pack_transposed(nx, nu, S, qp->RSQrq + k, nu); /* = d_ocp_qp_set_S */
            d_ocp_qp_set_r(k, (double *)r, qp);
            d_ocp_qp_set_Q(k, (double *)(d->Q + k * sA), qp);
            d_ocp_qp_set_q(k, (double *)(d->q + k * nx), qp);
        }
        set_box(h, k, d->lbu + k * nu, d->ubu + k * nu, k ? d->lbx + (k - 1) * nbx : NULL,
                k ? d->ubx + (k - 1) * nbx : NULL);
        if (ng > 0) {
            const double *C = d->C + k * sC, *D = d->D + k * sD;
            const double *lg = d->lg + k * ng, *ug = d->ug + k * ng;
            rowmaj_to_colmaj(ng, nu, D, mat);
            d_ocp_qp_set_D(k, mat, qp);
            if (k == 0) {
                double *cx = h->g0, *l = cx + ng, *u = l + ng;
                affine(ng, nx, C, d->x0, NULL, cx);
                for (int i = 0; i < ng; i++) {
                    l[i] = lg[i] - cx[i];
                    u[i] = ug[i] - cx[i];
                }
                set_general(h, 0, l, u);
            } else {
                rowmaj_to_colmaj(ng, nx, C, mat);
                d_ocp_qp_set_C(k, mat, qp);
                set_general(h, k, lg, ug);
            }
            if (h->soft) {
                d_ocp_qp_set_Zl(k, (double *)(d->Zl + k * ng), qp);
                d_ocp_qp_set_Zu(k, (double *)(d->Zu + k * ng), qp);
                d_ocp_qp_set_zl(k, (double *)(d->zl + k * ng), qp);
                d_ocp_qp_set_zu(k, (double *)(d->zu + k * ng), qp);
            }
        }
    }
    d_ocp_qp_set_Q(N, (double *)(d->Q + N * sA), qp);
    d_ocp_qp_set_q(N, (double *)(d->q + N * nx), qp);
    set_box(h, N, NULL, NULL, d->lbx + (N - 1) * nbx, d->ubx + (N - 1) * nbx);

    double t1 = now_s();
    int status = 0, iter = 0, screened = h->screen && solve_screened(h, d);
    if (!screened) {
        int ws_flag = h->reset_warm_start ? 0 : h->warm_start;
        d_ocp_qp_ipm_arg_set_warm_start(&ws_flag, h->arg);
        d_ocp_qp_ipm_solve(qp, h->sol, h->arg, h->ws);
        d_ocp_qp_ipm_get_status(h->ws, &status);
        d_ocp_qp_ipm_get_iter(h->ws, &iter);
        copy_solution(h, d);
    }
    double t2 = now_s();
    if (h->soft)
        for (int k = 0; k < N; k++) {
            if (screened) {
                memset(d->sl + k * ng, 0, sizeof(double) * (size_t)ng);
                memset(d->su + k * ng, 0, sizeof(double) * (size_t)ng);
                continue;
            }
            d_ocp_qp_sol_get_sl(k, h->sol, d->sl + k * ng);
            d_ocp_qp_sol_get_su(k, h->sol, d->su + k * ng);
        }
    int finite = 1;
    for (int i = 0; i < (N + 1) * nx && finite; i++)
        finite = isfinite(d->x[i]);
    for (int i = 0; i < N * nu && finite; i++)
        finite = isfinite(d->u[i]);
    if (!finite && status == 0)
        status = APHI_STATUS_NAN;
    /* never warm start from a failed iterate */
    h->reset_warm_start = !(status == 0 && finite);

    stats[0] = status;
    stats[1] = iter;
    stats[2] = t1 - t0;
    stats[3] = t2 - t1;
    d_ocp_qp_ipm_get_max_res_stat(h->ws, stats + 4);
    d_ocp_qp_ipm_get_max_res_eq(h->ws, stats + 5);
    d_ocp_qp_ipm_get_max_res_ineq(h->ws, stats + 6);
    d_ocp_qp_ipm_get_max_res_comp(h->ws, stats + 7);
    return status;
}
