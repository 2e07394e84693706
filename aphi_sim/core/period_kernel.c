/* The simulator's physics steps of one control period in C (aphi_sim/core/period_kernel.py):
 * Simulator._speed_rows, the loop of Simulator._advance (ctrl, mj_forwardSkip, mj_checkAcc,
 * mj_Euler, mj_forward, the raw readings, the motion-capture poses, the contact and body-collision
 * counts) and the readings' noise and tare of Simulator._samples.  The same MuJoCo calls in the
 * same order and the same double operations as the Python code (compiled without fused
 * multiply-adds or fast math), so the same state and samples bit for bit
 * (test/test_period_kernel.py).  Python keeps what it does not cover: non-finite speeds,
 * disturbances, a rotated wall (the contact force through numpy's product), the motion-capture
 * noise and delivery. */
#include <math.h>
#include <mujoco/mujoco.h>

/* MocapModel.capture's noise (aphi_sim/core/sensors.py): p + sigma_p n[0:3]; with sigma_a > 0 the
 * attitude q times small_rotation_quat(sigma_a n[3:6]) (libm's sqrt, sin and cos, as Python's
 * math), divided by sqrt(q . q) (numpy's q @ q of the four squares in order) and on the
 * hemisphere q_w >= 0.  out (7): the noisy p, q. */
static void mocap_noise(const double* p, const double* q, const double* n6, double sp, double sa, double* out)
{
    for (int i = 0; i < 3; ++i)
        out[i] = p[i] + sp * n6[i];
    if (!(sa > 0.0)) {
        for (int i = 0; i < 4; ++i)
            out[3 + i] = q[i];
        return;
    }
    const double x = sa * n6[3], y = sa * n6[4], z = sa * n6[5];
    const double a = sqrt(x * x + y * y + z * z);
    double r[4];
    if (a < 1e-12) {
        r[0] = 1.0; r[1] = 0.5 * x; r[2] = 0.5 * y; r[3] = 0.5 * z;
    } else {
        const double s = sin(0.5 * a) / a;
        r[0] = cos(0.5 * a); r[1] = s * x; r[2] = s * y; r[3] = s * z;
    }
    double m[4];
    m[0] = q[0] * r[0] - q[1] * r[1] - q[2] * r[2] - q[3] * r[3];
    m[1] = q[0] * r[1] + q[1] * r[0] + q[2] * r[3] - q[3] * r[2];
    m[2] = q[0] * r[2] - q[1] * r[3] + q[2] * r[0] + q[3] * r[1];
    m[3] = q[0] * r[3] + q[1] * r[2] - q[2] * r[1] + q[3] * r[0];
    const double nn = sqrt(((m[0] * m[0] + m[1] * m[1]) + m[2] * m[2]) + m[3] * m[3]);
    for (int i = 0; i < 4; ++i)
        m[i] = m[i] / nn;
    const int flip = m[0] < 0.0;
    for (int i = 0; i < 4; ++i)
        out[3 + i] = flip ? -m[i] : m[i];
}

/* mocap_noise for the load-time check against the Python code */
void aphi_mocap_noise(const double* p, const double* q, const double* n6, double sp, double sa, double* out)
{
    mocap_noise(p, q, n6, sp, sa, out);
}

/* par (doubles): [0] S, [1] n, [2] k (the step count before the period), [3] motion-capture
 * period (steps), [4] c_f, [5] w_max, [6] gamma_min - 1e-9, [7] gamma_max + 1e-9, [8] the
 * contact threshold (N), [9] body index, [10] contact-force sensor address (after "found"),
 * [11] crash sensor address, [12] 1: count contacts here (R_S = I), 0: leave them to Python (the
 * body collisions are counted here either way), [13] the tip site's index, [14] sigma_p, [15]
 * sigma_a of the motion capture, [52] 1: the captured poses with their noise (mocap_noise);
 * [16..27] sign, [28..39] bias, [40..51] sigma of the 12 readings; out: [60] thrusts outside
 * the bounds, [61] contact steps, [62] body-collision steps.
 * buf (doubles), S rows each: w (S n) in, then thrust (S n), speed (S n), z (the period's
 * standard normals, 12 per step and 6 more after a capture step's 12) in, y (S 12) the readings,
 * pose (S 7: p, q of a capture step, noisy with par[52]), fc (S 4: ncon > 0, the contact force in F_W), then the
 * ground truth of the last step (19): the body's xpos, xquat, qvel[0:6], the tip site's xpos and
 * its linear velocity (mj_objectVelocity, world frame: what Simulator._truth copies).
 * Returns 0, or -1 (nothing done) when a speed is not finite. */
int aphi_sim_period(const mjModel* m, mjData* d, double* par, double* buf)
{
    const int S = (int)par[0], n = (int)par[1], period = (int)par[3];
    const long k0 = (long)par[2];
    const double cf = par[4], wmax = par[5], tlo = par[6], thi = par[7], thr = par[8];
    const int body = (int)par[9], sc = (int)par[10], crash = (int)par[11], count = (int)par[12] != 0;
    const int site = (int)par[13], noisy = (int)par[52] != 0;
    const double sig_p = par[14], sig_a = par[15];
    const double* sign = par + 16, * bias = par + 28, * sigma = par + 40;
    double* w = buf, * th = buf + S * n, * sp = buf + 2 * S * n, * z = buf + 3 * S * n;
    double* y = z + 18 * S, * pose = y + 12 * S, * fc = pose + 7 * S;
    for (int i = 0; i < S * n; ++i)
        if (!isfinite(w[i]))
            return -1;
    int bad = 0;
    for (int i = 0; i < S * n; ++i) {  /* np.clip(w, 0, w_max) (NaN-free), th = w * w, th *= c_f */
        double v = w[i];
        v = v > 0.0 ? v : 0.0;
        v = v < wmax ? v : wmax;
        sp[i] = v;
        const double t = (v * v) * cf;
        th[i] = t;
        bad += (t < tlo) | (t > thi);
    }
    int contacts = 0, collisions = 0;
    const double* zn = z;
    for (int j = 0; j < S; ++j) {
        for (int i = 0; i < n; ++i)
            d->ctrl[i] = th[j * n + i];
        mj_forwardSkip(m, d, mjSTAGE_VEL, 0);
        mj_checkAcc(m, d);
        mj_Euler(m, d);
        mj_forward(m, d);
        const long k = k0 + 1 + j;
        double* yj = y + 12 * j;
        for (int i = 0; i < 12; ++i) {  /* y = sd * sign; y += bias; y += sigma * noise */
            double v = d->sensordata[i] * sign[i];
            v = v + bias[i];
            yj[i] = v + sigma[i] * zn[i];
        }
        zn += 12;
        if (k % period == 0) {
            double* pj = pose + 7 * j;
            if (noisy) {
                mocap_noise(d->xpos + 3 * body, d->xquat + 4 * body, zn, sig_p, sig_a, pj);
            } else {
                for (int i = 0; i < 3; ++i)
                    pj[i] = d->xpos[3 * body + i];
                for (int i = 0; i < 4; ++i)
                    pj[3 + i] = d->xquat[4 * body + i];
            }
            zn += 6;
        }
        double* fj = fc + 4 * j;
        fj[0] = d->ncon ? 1.0 : 0.0;
        if (d->ncon) {
            for (int i = 0; i < 3; ++i)
                fj[1 + i] = d->sensordata[sc + i];
            if (count) {  /* Simulator._contact with R_S = I */
                double fn = -fj[2];
                if (fn < 0.0)
                    fn = 0.0;
                contacts += fn > thr;
            }
            collisions += d->sensordata[crash] > 0.0;
        }
    }
    double* tr = fc + 4 * S, vel6[6];
    for (int i = 0; i < 3; ++i)
        tr[i] = d->xpos[3 * body + i];
    for (int i = 0; i < 4; ++i)
        tr[3 + i] = d->xquat[4 * body + i];
    for (int i = 0; i < 6; ++i)
        tr[7 + i] = d->qvel[i];
    for (int i = 0; i < 3; ++i)
        tr[13 + i] = d->site_xpos[3 * site + i];
    mj_objectVelocity(m, d, mjOBJ_SITE, site, vel6, 0);
    for (int i = 0; i < 3; ++i)
        tr[16 + i] = vel6[3 + i];
    par[60] = bad;
    par[61] = contacts;
    par[62] = collisions;
    return 0;
}
