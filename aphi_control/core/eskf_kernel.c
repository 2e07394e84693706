/* The numpy arithmetic of the estimated feedback in C: the ESKF's covariance (aphi_control/core/
 * estimator.py: Eskf._propagate, a chunk's transition matrix and P <- phi P phi^T + Q, and the
 * linear algebra of Eskf.update_mocap: S = H P H^T + R, X = S^-1 [y, H P], the gate's d^2, the
 * correction dx and the posterior covariance of _corrected) and the estimate's conversion to the
 * controller input (state.controller_input_from_body).  numpy's matrix products, dot products and
 * np.linalg.solve are calls of its bundled OpenBLAS; this file calls the very same functions
 * (their addresses from numpy_blas.py) with the arguments numpy passes, and does the elementwise
 * arithmetic in numpy's order (compiled without fused multiply-adds or fast math), so the results
 * are the same bit for bit (test/test_eskf_kernel.py). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef long long blas_int;
/* CBLAS with 64-bit integers */
typedef void (*gemm_fn)(int order, int ta, int tb, blas_int m, blas_int n, blas_int k, double alpha, const double *A,
                        blas_int lda, const double *B, blas_int ldb, double beta, double *C, blas_int ldc);
typedef void (*gemv_fn)(int order, int trans, blas_int m, blas_int n, double alpha, const double *A, blas_int lda,
                        const double *x, blas_int incx, double beta, double *y, blas_int incy);
typedef double (*dot_fn)(blas_int n, const double *x, blas_int incx, const double *y, blas_int incy);
/* LAPACK (Fortran interface, 64-bit integers) */
typedef void (*gesv_fn)(const blas_int *n, const blas_int *nrhs, double *A, const blas_int *lda, blas_int *ipiv,
                        double *B, const blas_int *ldb, blas_int *info);

enum { ROW_MAJOR = 101, COL_MAJOR = 102, NO_TRANS = 111, TRANS = 112 };

/* blas: the addresses of numpy's dgemm, dgemv, ddot and dgesv, in this order */
typedef struct {
    gemm_fn gemm;
    gemv_fn gemv;
    dot_fn dot;
    gesv_fn gesv;
} Blas;

/* A @ B of numpy for C-contiguous A (m, k) and B (k, n) with row strides lda, ldb into C (m, n)
 * contiguous: numpy's matmul calls dgemm unless a dimension is 1; k = 1 is its plain loop. */
static void matmul(const Blas *b, int m, int n, int k, const double *A, int lda, const double *B, int ldb,
                   int trans_b, double *C)
{
    if (k == 1) {
        for (int i = 0; i < m; ++i)
            for (int j = 0; j < n; ++j)
                C[i * n + j] = 0.0 + A[i * lda] * (trans_b ? B[j * ldb] : B[j]);
        return;
    }
    b->gemm(ROW_MAJOR, NO_TRANS, trans_b ? TRANS : NO_TRANS, m, n, k, 1.0, A, lda, B, ldb, 0.0, C, n);
}

/* phi P phi^T of numpy: (phi @ P) @ phi.T, both (15, 15) C-contiguous, into out */
static void sandwich(const Blas *b, const double *phi, const double *P, double *out)
{
    double T[225];
    matmul(b, 15, 15, 15, phi, 15, P, 15, 0, T);
    matmul(b, 15, 15, 15, T, 15, phi, 15, 1, out);
}

/* Eskf._propagate(P, g0, g1): H the n >= 1 history rows g0 + 1 .. g1 (31 columns each), P (15, 15)
 * C-contiguous, par = var_a, var_g, var_ba, var_bg; the propagated covariance into Pn. */
int aphi_eskf_propagate(const void *blas, const double *H, int n, const double *P, double *Pn, const double *par)
{
    const Blas *b = (const Blas *)blas;
    double w[5 * 64], M[5 * 13];
    if (n < 1 || n > 64)
        return 0;
    const double t_end = H[31 * (n - 1)];
    for (int r = 0; r < n; ++r) {
        const double t_i = H[31 * r], dt = H[31 * r + 1];
        const double lever = (t_end - t_i) + 0.5 * dt;
        const double dt2 = dt * dt;
        const double s2l = dt2 * lever;
        w[r] = dt;
        w[n + r] = dt * lever;
        w[2 * n + r] = dt2;
        w[3 * n + r] = s2l;
        w[4 * n + r] = s2l * lever;
    }
    matmul(b, 5, 13, n, w, n, H + 18, 31, 0, M);
    const double *M0 = M, *M1 = M + 13, *M2 = M + 26, *M3 = M + 39, *M4 = M + 52;
    const double tc = M0[12], s2 = M2[12], s2l = M3[12], s2ll = M4[12];
    const double dvx = M0[0], dvy = M0[1], dvz = M0[2], wx = M1[0], wy = M1[1], wz = M1[2];
    double phi[225];
    memset(phi, 0, sizeof phi);
    for (int i = 0; i < 15; ++i)
        phi[16 * i] = 1.0;
    for (int i = 0; i < 3; ++i)
        phi[15 * i + i + 3] = tc;
    const double dth[9] = {0.0, wz, -wy, -wz, 0.0, wx, wy, -wx, 0.0};
    const double dvth[9] = {0.0, dvz, -dvy, -dvz, 0.0, dvx, dvy, -dvx, 0.0};
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            const double nB = -M0[3 + 3 * i + j];
            phi[15 * i + 6 + j] = dth[3 * i + j];
            phi[15 * i + 9 + j] = -M1[3 + 3 * i + j];
            phi[15 * (3 + i) + 6 + j] = dvth[3 * i + j];
            phi[15 * (3 + i) + 9 + j] = nB;
            phi[15 * (6 + i) + 12 + j] = nB;
        }
    sandwich(b, phi, P, Pn);
    const double sa = par[0];
    const double q[5] = {sa * s2ll, sa * s2, par[1] * s2, par[2] * tc, par[3] * tc};
    for (int blk = 0; blk < 5; ++blk)
        for (int i = 0; i < 3; ++i)
            Pn[16 * (3 * blk + i)] = Pn[16 * (3 * blk + i)] + q[blk];
    const double qpv = sa * s2l;
    for (int i = 0; i < 3; ++i) {
        Pn[15 * i + i + 3] = Pn[15 * i + i + 3] + qpv;
        Pn[15 * (i + 3) + i] = Pn[15 * (i + 3) + i] + qpv;
    }
    return 1;
}

static const int MEAS[6] = {0, 1, 2, 6, 7, 8};

/* Whether every x[i] is finite and below 1e300 in magnitude: then numpy's sum of n <= 225 of them
 * is finite (with a larger one the caller decides with numpy). */
static int small(const double *x, int n)
{
    for (int i = 0; i < n; ++i)
        if (!(fabs(x[i]) < 1e300))
            return 0;
    return 1;
}

/* The gain of Eskf.update_mocap: P (15, 15) C-contiguous, y (6,) the innovation, Rm (6, 6) the
 * measurement covariance, gate the chi-square bound.  Out: d2 (out[0]), dx (out[1 .. 15]) and the
 * posterior covariance P_post (out[16 .. 240]) of _corrected.  Returns 0: accepted (dx, P_post
 * finite); 1: S singular (np.linalg.solve's LinAlgError); 2: d2 not finite; 3: gated (d2 > gate);
 * 4: dx or P_post not finite; 5: undecided (a value too large to tell whether numpy's sum is
 * finite: the caller runs the numpy code). */
int aphi_eskf_gain(const void *blas, const double *P, const double *y, const double *Rm, double gate, double *out)
{
    const Blas *b = (const Blas *)blas;
    double PHt[90], A[36], B[96], X[96];
    blas_int ipiv[6], info = 0;
    const blas_int n6 = 6, nrhs = 16;
    for (int i = 0; i < 15; ++i)
        for (int j = 0; j < 6; ++j)
            PHt[6 * i + j] = P[15 * i + MEAS[j]];
    for (int i = 0; i < 6; ++i)  /* S = PHt.take(MEAS, axis=0) + R, column-major for dgesv */
        for (int j = 0; j < 6; ++j)
            A[i + 6 * j] = PHt[6 * MEAS[i] + j] + Rm[6 * i + j];
    for (int i = 0; i < 6; ++i) {  /* rhs = [y, PHt^T] (6, 16), column-major */
        B[i] = y[i];
        for (int j = 0; j < 15; ++j)
            B[i + 6 * (1 + j)] = PHt[6 * j + i];
    }
    b->gesv(&n6, &nrhs, A, &n6, ipiv, B, &n6, &info);
    if (info != 0)
        return 1;
    for (int i = 0; i < 6; ++i)  /* X (6, 16) C-contiguous, as numpy returns it */
        for (int j = 0; j < 16; ++j)
            X[16 * i + j] = B[i + 6 * j];
    const double d2 = 0.0 + b->dot(6, y, 1, X, 16);
    out[0] = d2;
    if (!isfinite(d2))
        return 2;
    if (d2 > gate)
        return 3;
    double *dx = out + 1, *Pp = out + 16, T[225];
    b->gemv(COL_MAJOR, TRANS, 6, 15, 1.0, PHt, 6, X, 16, 0.0, dx, 1);
    matmul(b, 15, 15, 6, PHt, 6, X + 1, 16, 0, T);
    for (int i = 0; i < 225; ++i)
        T[i] = P[i] - T[i];
    const double dx6 = dx[6], dx7 = dx[7], dx8 = dx[8];
    if (dx6 * dx6 + dx7 * dx7 + dx8 * dx8 > 1e-6) {  /* G = I + [dtheta / 2]x on the attitude block */
        double G[225], U[225];
        memset(G, 0, sizeof G);
        for (int i = 0; i < 15; ++i)
            G[16 * i] = 1.0;
        const double sk[9] = {0.0, -dx8, dx7, dx8, 0.0, -dx6, -dx7, dx6, 0.0};
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j)
                G[15 * (6 + i) + 6 + j] = G[15 * (6 + i) + 6 + j] + 0.5 * sk[3 * i + j];
        sandwich(b, G, T, U);
        memcpy(T, U, sizeof U);
    }
    for (int i = 0; i < 15; ++i)
        for (int j = 0; j < 15; ++j)
            Pp[15 * i + j] = 0.5 * (T[15 * i + j] + T[15 * j + i]);
    if (small(dx, 15) && small(Pp, 225))
        return 0;
    for (int i = 0; i < 240; ++i)  /* a non-finite value makes the sum non-finite */
        if (!isfinite(out[1 + i]))
            return 4;
    return 5;
}

/* state.controller_input_from_body of the estimate (the numpy and Python-float code it stands
 * for: quat_to_matrix, ee_from_body's two products R @ o and R @ (omega x o) through numpy's
 * dgemv, matrix_to_euler, q / sqrt(q . q) through numpy's ddot).  q (4), p, v, omega, o (3) the
 * body state and the tip offset.  out (22): R (9, row-major), p_world_ee, v_world_ee, eta (3 each),
 * the unit q (4).  Returns 0 (nothing done: the caller runs the Python code) unless every input is
 * finite. */
int aphi_input_from_body(const void *blas, const double *q_in, const double *p, const double *v, const double *om,
                         const double *o, double *out)
{
    const Blas *b = (const Blas *)blas;
    const double *ins[5] = {q_in, p, v, om, o};
    const int lens[5] = {4, 3, 3, 3, 3};
    for (int k = 0; k < 5; ++k)
        for (int i = 0; i < lens[k]; ++i)
            if (!isfinite(ins[k][i]))
                return 0;
    double w = q_in[0], x = q_in[1], y = q_in[2], z = q_in[3];
    const double n = sqrt(w * w + x * x + y * y + z * z);
    if (!(n > 0.0))
        return 0;  /* Python's ZeroDivisionError */
    w = w / n; x = x / n; y = y / n; z = z / n;
    double *R = out;
    R[0] = 1.0 - 2.0 * (y * y + z * z); R[1] = 2.0 * (x * y - w * z); R[2] = 2.0 * (x * z + w * y);
    R[3] = 2.0 * (x * y + w * z); R[4] = 1.0 - 2.0 * (x * x + z * z); R[5] = 2.0 * (y * z - w * x);
    R[6] = 2.0 * (x * z - w * y); R[7] = 2.0 * (y * z + w * x); R[8] = 1.0 - 2.0 * (x * x + y * y);
    double Ro[3], c[3], Rc[3];
    b->gemv(COL_MAJOR, TRANS, 3, 3, 1.0, R, 3, o, 1, 0.0, Ro, 1);
    c[0] = om[1] * o[2] - om[2] * o[1];
    c[1] = om[2] * o[0] - om[0] * o[2];
    c[2] = om[0] * o[1] - om[1] * o[0];
    b->gemv(COL_MAJOR, TRANS, 3, 3, 1.0, R, 3, c, 1, 0.0, Rc, 1);
    for (int i = 0; i < 3; ++i) {
        out[9 + i] = p[i] + Ro[i];
        out[12 + i] = v[i] + Rc[i];
    }
    double r20 = R[6] < 1.0 ? R[6] : 1.0;  /* max(-1.0, min(1.0, R[2, 0])) of Python */
    r20 = r20 > -1.0 ? r20 : -1.0;
    out[15] = atan2(R[7], R[8]);
    out[16] = -asin(r20);
    out[17] = atan2(R[3], R[0]);
    const double norm = sqrt(0.0 + b->dot(4, q_in, 1, q_in, 1));
    for (int i = 0; i < 4; ++i)
        out[18 + i] = q_in[i] / norm;
    return 1;
}

/* Eskf.feedback's body state of the latest history row (31 columns: p at 8, v at 11, q at 14; q
 * on the hemisphere q_w >= 0 by negation, omega = w_last - bg of the Python floats) through
 * aphi_input_from_body.  wb (6): w_last, bg.  out (25): aphi_input_from_body's 22, then omega.
 * Returns 0 (the caller runs the Python code) unless every value is finite. */
int aphi_feedback_input(const void *blas, const double *row, const double *wb, const double *o, double *out)
{
    double q[4], om[3];
    const int flip = row[14] < 0.0;
    for (int i = 0; i < 4; ++i)
        q[i] = flip ? -row[14 + i] : row[14 + i];
    for (int i = 0; i < 3; ++i)
        om[i] = wb[i] - wb[3 + i];
    if (!aphi_input_from_body(blas, q, row + 8, row + 11, om, o, out))
        return 0;
    for (int i = 0; i < 3; ++i)
        out[22 + i] = om[i];
    return 1;
}

/* _qmul_unit(a, b) of estimator.py (Python floats): the Hamilton product a b renormalised */
static void qmul_unit(const double *a, const double *b, double *out)
{
    const double w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    const double x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    const double y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    const double z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
    const double k = 1.0 / sqrt(w * w + x * x + y * y + z * z);
    out[0] = w * k; out[1] = x * k; out[2] = y * k; out[3] = z * k;
}

/* Eskf._rewrite_from's re-integration of the n >= 1 history rows H (31 columns each, contiguous)
 * after the row whose state was set to x = p (3), v (3), q (4): the rotation increments (numpy's
 * elementwise products, einsum's sum of the three squares, sqrt, cos, max(th, 1e-30), sin), the
 * attitudes by _qmul_unit in order, their rotation matrices (the outer products q q^T times
 * QQ (16, 9) through numpy's dgemm), the mean rotations, the specific force in F_W (numpy's
 * batched matmul: one dgemv per row), the velocities and positions by numpy's cumsum; written into
 * the rows' p, v, q, a and mean-rotation columns.  bias = ba (3), bg (3); g the gravity; QQ the
 * estimator's _QQ_TO_R; R_last (9) the rotation of the last attitude.  Returns 0 (nothing done)
 * if the work space cannot be allocated. */
int aphi_eskf_rewrite(const void *blas, double *H, int n, const double *x, const double *bias, double g,
                      const double *QQ, double *R_last)
{
    const Blas *b = (const Blas *)blas;
    if (n < 1)
        return 0;
    double *work = (double *)malloc(sizeof(double) * (size_t)(4 * n + 41 * (n + 1)));
    if (!work)
        return 0;
    double *inc = work, *qs = inc + 4 * n, *qq = qs + 4 * (n + 1), *Rs = qq + 16 * (n + 1);
    const double *ba = bias, *bg = bias + 3;
    for (int r = 0; r < n; ++r) {
        const double *h = H + 31 * r;
        const double dt = h[1];
        double rot[3];
        for (int i = 0; i < 3; ++i)
            rot[i] = (h[5 + i] - bg[i]) * dt;
        double th = sqrt((rot[0] * rot[0] + rot[1] * rot[1] + rot[2] * rot[2]) + 0.0);
        inc[4 * r] = cos(0.5 * th);
        th = (th > 1e-30 || isnan(th)) ? th : 1e-30;  /* np.maximum(th, 1e-30): NaN passes */
        const double s = sin(0.5 * th) / th;
        for (int i = 0; i < 3; ++i)
            inc[4 * r + 1 + i] = rot[i] * s;
    }
    for (int i = 0; i < 4; ++i)
        qs[i] = x[6 + i];
    for (int r = 0; r < n; ++r)
        qmul_unit(qs + 4 * r, inc + 4 * r, qs + 4 * (r + 1));
    for (int r = 0; r <= n; ++r)
        for (int i = 0; i < 4; ++i)
            for (int k = 0; k < 4; ++k)
                qq[16 * r + 4 * i + k] = qs[4 * r + i] * qs[4 * r + k];
    matmul(b, n + 1, 9, 16, qq, 16, QQ, 9, 0, Rs);
    double vel[3] = {0.0, 0.0, 0.0}, dpos[3] = {0.0, 0.0, 0.0};  /* the two cumsums */
    for (int r = 0; r < n; ++r) {
        double *h = H + 31 * r;
        const double dt = h[1];
        double Rb[9], u[3], a[3];
        for (int i = 0; i < 9; ++i)
            Rb[i] = 0.5 * (Rs[9 * r + i] + Rs[9 * (r + 1) + i]);
        for (int i = 0; i < 3; ++i)
            u[i] = h[2 + i] - ba[i];
        b->gemv(COL_MAJOR, TRANS, 3, 3, 1.0, Rb, 3, u, 1, 0.0, a, 1);
        for (int i = 0; i < 3; ++i) {
            const double acc = i == 2 ? a[2] - g : a[i];
            const double dv = acc * dt;
            vel[i] = r ? vel[i] + dv : dv;
            const double v_k = x[3 + i] + vel[i];
            const double step = (v_k - 0.5 * dv) * dt;
            dpos[i] = r ? dpos[i] + step : step;
            h[8 + i] = x[i] + dpos[i];
            h[11 + i] = v_k;
            h[18 + i] = a[i];
        }
        for (int i = 0; i < 4; ++i)
            h[14 + i] = qs[4 * (r + 1) + i];
        for (int i = 0; i < 9; ++i)
            h[21 + i] = Rb[i];
    }
    for (int i = 0; i < 9; ++i)
        R_last[i] = Rs[9 * n + i];
    free(work);
    return 1;
}

/* Eskf.update_mocap of a capture at the latest history row (estimator.py, the Python floats of
 * _qmul, _qconj, _qlog, _qexp and _qmul_unit; libm's sqrt, atan2, sin, cos as Python's math):
 * the covariance of the newest snapshot Ps propagated over its ns later rows Hs (ns = 0: Ps
 * itself), the innovation y = [p_m - p, qlog(q_m q^-1)], the gain (aphi_eskf_gain: d2, dx, P_post
 * into out (241)) and, when accepted, the correction of the row (31 columns: p, v, q) and of the
 * biases bias (6: ba, bg, in place).  par = var_a, var_g, var_ba, var_bg (the propagation).
 * Returns aphi_eskf_gain's code (the row and biases changed only on 0, accepted), or 6: not
 * covered (a chunk over 64 rows), nothing done. */
int aphi_eskf_update_latest(const void *blas, const double *Hs, int ns, const double *Ps, double *row,
                            const double *pm, const double *qm, const double *Rm, double gate, const double *par,
                            double *bias, double *out)
{
    double Pc[225];
    const double *P = Ps;
    if (ns > 0) {
        if (!aphi_eskf_propagate(blas, Hs, ns, Ps, Pc, par))
            return 6;
        P = Pc;
    }
    double y[6];
    for (int i = 0; i < 3; ++i)
        y[i] = pm[i] - row[8 + i];
    const double *q = row + 14;
    const double c[4] = {q[0], -q[1], -q[2], -q[3]};
    double e[4];  /* _qmul(q_m, conj(q)) */
    e[0] = qm[0] * c[0] - qm[1] * c[1] - qm[2] * c[2] - qm[3] * c[3];
    e[1] = qm[0] * c[1] + qm[1] * c[0] + qm[2] * c[3] - qm[3] * c[2];
    e[2] = qm[0] * c[2] - qm[1] * c[3] + qm[2] * c[0] + qm[3] * c[1];
    e[3] = qm[0] * c[3] + qm[1] * c[2] - qm[2] * c[1] + qm[3] * c[0];
    if (e[0] < 0.0)
        for (int i = 0; i < 4; ++i)
            e[i] = -e[i];
    const double n = sqrt(e[1] * e[1] + e[2] * e[2] + e[3] * e[3]);
    if (n < 1e-12) {
        for (int i = 0; i < 3; ++i)
            y[3 + i] = 2.0 * e[1 + i];
    } else {
        const double k = 2.0 * atan2(n, e[0]) / n;
        for (int i = 0; i < 3; ++i)
            y[3 + i] = k * e[1 + i];
    }
    const int code = aphi_eskf_gain(blas, P, y, Rm, gate, out);
    if (code != 0)
        return code;
    const double *dx = out + 1;
    double r[4];  /* _qexp(dx[6:9]) */
    const double x = dx[6], yy = dx[7], z = dx[8];
    const double th = sqrt(x * x + yy * yy + z * z);
    if (th < 1e-12) {
        r[0] = 1.0; r[1] = 0.5 * x; r[2] = 0.5 * yy; r[3] = 0.5 * z;
    } else {
        const double s = sin(0.5 * th) / th;
        r[0] = cos(0.5 * th); r[1] = s * x; r[2] = s * yy; r[3] = s * z;
    }
    double qn[4];
    qmul_unit(r, q, qn);
    for (int i = 0; i < 3; ++i) {
        row[8 + i] = row[8 + i] + dx[i];
        row[11 + i] = row[11 + i] + dx[3 + i];
    }
    for (int i = 0; i < 4; ++i)
        row[14 + i] = qn[i];
    for (int i = 0; i < 6; ++i)
        bias[i] = bias[i] + dx[9 + i];
    return 0;
}
