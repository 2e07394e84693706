/* WaypointTrajectory.horizon in C (aphi_base/trajectory.py): the N + 1 points of a reference
 * horizon, each the operations of WaypointTrajectory._point on the same doubles in the same
 * order (compiled without fused multiply-adds), so the same floats as the Python loop
 * (test/test_trajectory_horizon.py). */

/* Largest i with x[i] <= t, plus one (Python's bisect.bisect_right). */
static int bisect_right(const double* x, int n, double t)
{
    int lo = 0, hi = n;
    while (lo < hi) {
        const int mid = (lo + hi) / 2;
        if (t < x[mid])
            hi = mid;
        else
            lo = mid + 1;
    }
    return lo;
}

/* W waypoints: times T, positions P (W x 3), differences dP ((W - 1) x 3), spans and squared
 * spans (W - 1), yaws Y (W); nF force steps at f_times with rows f_rows ((nF + 1) x 3, row 0 the
 * zero force before the first).  Writes the points t0 + k T_st, k = 0..N, into p, v, a, f
 * ((N + 1) x 3) and the yaw into eta[3 k + 2] (roll and pitch 0).  data: the addresses of T, P,
 * dP, spans, spans2, Y, f_times, f_rows; outs: those of p, v, a, eta, f; par: W, nF, t0, N, T_st. */
void aphi_horizon(const double* const* data, double* const* outs, const double* par)
{
    const double* T = data[0], * P = data[1], * dP = data[2], * spans = data[3], * spans2 = data[4];
    const double* Y = data[5], * f_times = data[6], * f_rows = data[7];
    double* p = outs[0], * v = outs[1], * a = outs[2], * eta = outs[3], * f = outs[4];
    const int W = (int)par[0], nF = (int)par[1], N = (int)par[3];
    const double t0 = par[2], T_st = par[4];
    for (int k = 0; k <= N; ++k) {
        const double t = t0 + (double)k * T_st;
        double* pk = p + 3 * k, * vk = v + 3 * k, * ak = a + 3 * k;
        if (t <= T[0] || t >= T[W - 1]) {
            const int j = t <= T[0] ? 0 : W - 1;
            for (int c = 0; c < 3; ++c) {
                pk[c] = P[3 * j + c];
                vk[c] = 0.0;
                ak[c] = 0.0;
            }
            eta[3 * k + 2] = Y[j];
        } else {
            const int i = bisect_right(T, W, t) - 1;
            const double dt = spans[i];
            const double s = (t - T[i]) / dt;
            const double s2 = s * s, s3 = s2 * s;
            const double b = 10.0 * s3 - 15.0 * s3 * s + 6.0 * s3 * s2;
            const double db = 30.0 * s2 - 60.0 * s3 + 30.0 * s2 * s2;
            const double ddb = 60.0 * s - 180.0 * s2 + 120.0 * s3;
            const double vs = db / dt, as = ddb / spans2[i];
            for (int c = 0; c < 3; ++c) {
                const double d = dP[3 * i + c];
                pk[c] = P[3 * i + c] + b * d;
                vk[c] = vs * d;
                ak[c] = as * d;
            }
            eta[3 * k + 2] = Y[i] + b * (Y[i + 1] - Y[i]);
        }
        eta[3 * k] = 0.0;
        eta[3 * k + 1] = 0.0;
        const double* fr = f_rows + 3 * bisect_right(f_times, nF, t);
        for (int c = 0; c < 3; ++c)
            f[3 * k + c] = fr[c];
    }
}
