/* The 1 kHz arithmetic of the in-process loop in C (aphi_control/core/rate_kernel.py): the
 * accepted-sample path of Eskf.predict, the good-sample path of FtFilter.update and the armed
 * period of the rotorcraft's ESC and rotor-failure detector.  Each is a transcription of the
 * Python-float code it stands for: the same operations on the same doubles in the same order
 * (compiled without fused multiply-adds or fast math), so the results are the same bit for bit
 * (test/test_rate_kernel.py).  Any sample the fast path does not cover (rejected, spiked, the
 * history buffer full, a failure detected, ...) is left to the Python code: each function stops
 * before it and says how far it got. */
#include <math.h>
#include <string.h>

/* ------------------------------------------------------------------ Eskf.predict */

/* State st (29): t, p (3), v (3), q (4), R (9, row-major), ba (3), bg (3), w_last (3).
 * h: the history buffer (rows of 31 columns), row `row` is the next to write, `rows` in all.
 * par: row, rows, due, S, g, max_f2, max_w2 (the integers as doubles: one pointer per scalar
 * block keeps the Python call cheap).
 * Consumes samples (imu[7 s ..]: t, specific force (3), angular rate (3)) while each is accepted (t > st.t, |f|^2 <= max_f2,
 * |w|^2 <= max_w2) and a row is free, at most `due` of them (the samples until the next covariance
 * snapshot); returns how many it consumed. */
int aphi_eskf_predict(double* st, double* h, const double* imu, const double* par)
{
    int row = (int)par[0];
    const int rows = (int)par[1], due = (int)par[2], S = (int)par[3];
    const double g = par[4], max_f2 = par[5], max_w2 = par[6];
    int s = 0;
    for (; s < S && s < due && row < rows; ++s, ++row) {
        const double* x = imu + 7 * s;
        const double t = x[0];
        const double fx = x[1], fy = x[2], fz = x[3];
        const double wx = x[4], wy = x[5], wz = x[6];
        if (!(t > st[0] && fx * fx + fy * fy + fz * fz <= max_f2 && wx * wx + wy * wy + wz * wz <= max_w2))
            break;
        double* p = st + 1, * v = st + 4, * q = st + 7, * Ra = st + 11, * ba = st + 20, * bg = st + 23;
        const double dt = t - st[0];
        const double ax = (wx - bg[0]) * dt, ay = (wy - bg[1]) * dt, az = (wz - bg[2]) * dt;
        const double th2 = ax * ax + ay * ay + az * az;
        double sn, c;
        if (th2 > 1e-12) {
            const double th = sqrt(th2);
            sn = sin(0.5 * th) / th;
            c = cos(0.5 * th);
        } else {
            sn = 0.5 - th2 / 48.0;
            c = 1.0 - th2 / 8.0;
        }
        const double bx = sn * ax, by = sn * ay, bz = sn * az;
        const double aw = q[0], qx = q[1], qy = q[2], qz = q[3];
        double nw = aw * c - qx * bx - qy * by - qz * bz;
        double nx = aw * bx + qx * c + qy * bz - qz * by;
        double ny = aw * by - qx * bz + qy * c + qz * bx;
        double nz = aw * bz + qx * by - qy * bx + qz * c;
        const double k = 1.0 / sqrt(nw * nw + nx * nx + ny * ny + nz * nz);
        nw = nw * k; nx = nx * k; ny = ny * k; nz = nz * k;
        double Rb[9] = {
            1.0 - 2.0 * (ny * ny + nz * nz), 2.0 * (nx * ny - nw * nz), 2.0 * (nx * nz + nw * ny),
            2.0 * (nx * ny + nw * nz), 1.0 - 2.0 * (nx * nx + nz * nz), 2.0 * (ny * nz - nw * nx),
            2.0 * (nx * nz - nw * ny), 2.0 * (ny * nz + nw * nx), 1.0 - 2.0 * (nx * nx + ny * ny),
        };
        double r[9];
        for (int i = 0; i < 9; ++i) r[i] = 0.5 * (Ra[i] + Rb[i]);
        const double ux = fx - ba[0], uy = fy - ba[1], uz = fz - ba[2];
        const double sx = r[0] * ux + r[1] * uy + r[2] * uz;
        const double sy = r[3] * ux + r[4] * uy + r[5] * uz;
        const double sz = r[6] * ux + r[7] * uy + r[8] * uz;
        const double gz = sz - g;
        const double h2 = 0.5 * dt * dt;
        const double px = p[0] + v[0] * dt + sx * h2, py = p[1] + v[1] * dt + sy * h2, pz = p[2] + v[2] * dt + gz * h2;
        const double vx = v[0] + sx * dt, vy = v[1] + sy * dt, vz = v[2] + gz * dt;
        p[0] = px; p[1] = py; p[2] = pz;
        v[0] = vx; v[1] = vy; v[2] = vz;
        q[0] = nw; q[1] = nx; q[2] = ny; q[3] = nz;
        memcpy(Ra, Rb, sizeof Rb);
        st[0] = t;
        st[26] = wx; st[27] = wy; st[28] = wz;
        double* o = h + 31 * (long)row;
        const double vals[31] = {t, dt, fx, fy, fz, wx, wy, wz, px, py, pz, vx, vy, vz, nw, nx, ny, nz, sx, sy, sz,
                                 r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], 1.0};
        memcpy(o, vals, sizeof vals);
    }
    return s;
}

/* ------------------------------------------------------------------ FtFilter.update */

/* State st: bias (6), last good wrench (6), last surface-frame force (3), then per low-pass
 * section z1 (6) and z2 (6); sec: per section b0, b1, b2, a1, a2.  par: n_sec, S, the saturation
 * force and torque, the squared spike threshold, then R (9, row-major): the rotation of the block
 * into the surface frame.  Consumes samples (ft[7 s ..]: t, force, torque) while
 * each is finite, no spike (|f - last good f|^2 <= spike2) and its rotated force finite; for each:
 * the saturation flag (counted in counts[0]), last good = it, the tared force rotated, the
 * low-pass; out (13): the low-passed and the raw surface-frame force / torque of the last sample
 * and its time, counts[1] = its saturation flag.  Returns how many samples it consumed. */
int aphi_ft_update(double* st, const double* sec, const double* ft, double* out, int* counts, const double* par)
{
    const int n_sec = (int)par[0], S = (int)par[1];
    const double sat_f = par[2], sat_t = par[3], spike2 = par[4];
    const double* R = par + 5;
    int s = 0;
    double* bias = st, * good = st + 6, * fs_last = st + 12, * z = st + 15;
    for (; s < S; ++s) {
        const double* x6 = ft + 7 * s + 1;
        const double ts = ft[7 * s];
        const double fx = x6[0], fy = x6[1], fz = x6[2], tx = x6[3], ty = x6[4], tz = x6[5];
        if (!isfinite(ts) || !isfinite(fx + fy + fz + tx + ty + tz))
            break;
        const double dx = fx - good[0], dy = fy - good[1], dz = fz - good[2];
        if (dx * dx + dy * dy + dz * dz > spike2)
            break;
        const double ex = fx - bias[0], ey = fy - bias[1], ez = fz - bias[2];
        const double f0 = R[0] * ex + R[1] * ey + R[2] * ez;
        const double f1 = R[3] * ex + R[4] * ey + R[5] * ez;
        const double f2 = R[6] * ex + R[7] * ey + R[8] * ez;
        if (!isfinite(f0 + f1 + f2))
            break;
        const int saturated = (fabs(fx) >= sat_f || fabs(fy) >= sat_f || fabs(fz) >= sat_f
                               || fabs(tx) >= sat_t || fabs(ty) >= sat_t || fabs(tz) >= sat_t);
        counts[0] += saturated;
        counts[1] = saturated;
        memcpy(good, x6, 6 * sizeof(double));
        fs_last[0] = f0; fs_last[1] = f1; fs_last[2] = f2;
        double x[6] = {f0, f1, f2, tx - bias[3], ty - bias[4], tz - bias[5]};
        memcpy(out + 6, x, sizeof x);
        for (int k = 0; k < n_sec; ++k) {
            const double* c = sec + 5 * k;
            double* z1 = z + 12 * k, * z2 = z1 + 6;
            for (int i = 0; i < 6; ++i) {
                const double y = c[0] * x[i] + z1[i];
                z1[i] = c[1] * x[i] - c[3] * y + z2[i];
                z2[i] = c[2] * x[i] - c[4] * y;
                x[i] = y;
            }
        }
        memcpy(out, x, sizeof x);
        out[12] = ts;
    }
    return s;
}

/* ------------------------------------------------------------------ Rotorcraft.period (armed) */

/* EscModel.advance, armed: the command clipped to [lo, hi] (into held), the exact first-order
 * step, the two acceleration bounds at the speed of the start of the step.  c: dec, d0, d1, a0,
 * a1, lo, hi. */
static void esc_armed(int n, const double* c, const double* cmd, double* speed, double* held)
{
    const double dec = c[0], d0 = c[1], d1 = c[2], a0 = c[3], a1 = c[4], lo = c[5], hi = c[6];
    const double rest = 1.0 - dec;
    for (int i = 0; i < n; ++i) {
        double u = cmd[i] >= lo ? cmd[i] : lo;
        u = u <= hi ? u : hi;
        held[i] = u;
        const double w = speed[i];
        double v = w * dec + u * rest;
        double b = w * d1 - d0;
        v = v >= b ? v : b;
        b = w * a1 + a0;
        speed[i] = v <= b ? v : b;
    }
}

/* The S physics steps of a period from t (s) with the command cmd (n, Hz) held: the ESC (speed,
 * held; coefficients c_esc) and, until it declares a failure, the rotor-failure detector (its own
 * ESC model dspeed, dheld, c_det; residual threshold thr, persistence limit; since: the time each
 * rotor became suspect, NaN if it is not; residual: |measured - expected| of its last step).
 * state (7 x n): cmd, speed, held, dspeed, dheld, since, residual; par: S, n, t, dt, thr, limit.
 * out (S x n): the measured speeds of each step.  Returns the step at which the detector declared
 * a failure (its rotor in *rotor), or -1. */
int aphi_esc_period(double* state, const double* c_esc, const double* c_det, double* out, int* rotor,
                    const double* par)
{
    const int S = (int)par[0], n = (int)par[1];
    const double t = par[2], dt = par[3], thr = par[4], limit = par[5];
    const double* cmd = state;
    double* speed = state + n, * held = state + 2 * n, * dspeed = state + 3 * n, * dheld = state + 4 * n;
    double* since = state + 5 * n, * residual = state + 6 * n;
    int failed = -1;
    for (int j = 0; j < S; ++j) {
        esc_armed(n, c_esc, cmd, speed, held);
        memcpy(out + (size_t)j * n, speed, (size_t)n * sizeof(double));
        if (failed >= 0)
            continue;
        const double t_end = t + (double)(j + 1) * dt;
        esc_armed(n, c_det, cmd, dspeed, dheld);
        int any = 0;
        for (int i = 0; i < n; ++i) {
            const double r = fabs(speed[i] - dspeed[i]);
            residual[i] = r;
            if (r > thr) {
                any = 1;
                if (since[i] != since[i])
                    since[i] = t_end;
            } else {
                since[i] = NAN;
            }
        }
        if (any) {
            for (int i = 0; i < n; ++i) {
                if (residual[i] > thr && t_end - since[i] >= limit) {
                    failed = j;
                    *rotor = i;
                    break;
                }
            }
        }
    }
    return failed;
}

/* ------------------------------------------------------------------ Eskf position variances */

/* The position variances of Eskf._propagate's covariance without the rest of it: for the n
 * stored rows H (31 columns each) after the snapshot P (15 x 15), the chunk's integrals (tc, W,
 * E, s2ll) and the quadratic forms phi_i P phi_i^T + var_a s2ll of the three position rows of
 * the transition matrix.  The sums run in another order than numpy's matrix products, so each
 * value comes with the sum of the absolute values of its terms (out[3 + i]): the caller decides
 * a comparison from them only with a margin far above any rounding, and otherwise computes the
 * covariance itself.  out: the three variances, then the three absolute sums.  Returns 0 (and
 * nothing) unless every entry of P and of the rows is finite and below 1e50 in magnitude (then
 * the propagated covariance and its sum are finite). */
int aphi_eskf_position_var(const double* H, int n, const double* P, double var_a, double* out)
{
    const double big = 1e50;
    for (int i = 0; i < 225; ++i)
        if (!(fabs(P[i]) < big))
            return 0;
    for (int i = 0; i < 31 * n; ++i)
        if (!(fabs(H[i]) < big))
            return 0;
    const double t_end = H[31 * (n - 1)];
    double tc = 0.0, s2ll = 0.0, W[3] = {0.0, 0.0, 0.0}, E[9] = {0.0};
    for (int r = 0; r < n; ++r) {
        const double* x = H + 31 * r;
        const double dt = x[1];
        const double lever = (t_end - x[0]) + 0.5 * dt;
        const double wdl = dt * lever;
        tc += dt;
        s2ll += dt * dt * lever * lever;
        for (int k = 0; k < 3; ++k) W[k] += wdl * x[18 + k];
        for (int k = 0; k < 9; ++k) E[k] += wdl * x[21 + k];
    }
    const double rows[3][3] = {{0.0, W[2], -W[1]}, {-W[2], 0.0, W[0]}, {W[1], -W[0], 0.0}};  /* -[W]x */
    for (int i = 0; i < 3; ++i) {
        int idx[8] = {i, 3 + i, 6, 7, 8, 9, 10, 11};
        double val[8] = {1.0, tc, rows[i][0], rows[i][1], rows[i][2], -E[3 * i], -E[3 * i + 1], -E[3 * i + 2]};
        double q = 0.0, qa = 0.0;
        for (int a = 0; a < 8; ++a)
            for (int b = 0; b < 8; ++b) {
                const double term = val[a] * P[15 * idx[a] + idx[b]] * val[b];
                q += term;
                qa += fabs(term);
            }
        out[i] = q + var_a * s2ll;
        out[3 + i] = qa + fabs(var_a * s2ll);
    }
    return 1;
}

/* Eskf._position_std_within's decision from aphi_eskf_position_var (same arguments, out (6) its
 * output) and bound = max_position_std_m ** 2: 1 when every variance is below the bound, 0 when
 * one is not, each farther from it than 1e-9 of its absolute sum plus the bound; -1 undecided
 * (or not covered: the caller decides with the covariance). */
int aphi_eskf_position_within(const double* H, int n, const double* P, double var_a, double bound, double* out)
{
    if (!aphi_eskf_position_var(H, n, P, var_a, out))
        return -1;
    for (int i = 0; i < 3; ++i)
        if (fabs(out[i] - bound) <= 1e-9 * (out[3 + i] + bound))
            return -1;
    return out[0] < bound && out[1] < bound && out[2] < bound;
}
