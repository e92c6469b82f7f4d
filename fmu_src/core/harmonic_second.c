/*
 * Method 3 of the compensator with the higher harmonics of harmonics.md: the second-order
 * averaging of second_approximation.c (the same construction, zero-mean, pole-regular
 * vector form) for the torque A(c)(up x k) + B(c)(up - c k) with six harmonics.
 *
 * The construction at a frozen axis K, with m(K, tau) a trigonometric polynomial of degree
 * <= 6 in tau: A1 = <m>, U1 = int (m - A1) (zero mean), the integrand I = Dm U1 - DU1 A1
 * of degree <= 12, A2 = <I>, U2 = int (I - A2). It is evaluated exactly (to rounding) by
 * the discrete Fourier transform over HS_SAMPLES = 32 points of one period (no aliasing
 * below harmonic 16): hs_spectral. With DU1 A1 = int (Dm A1 - <Dm A1>), the Fourier
 * coefficients of I are those of Dm U1 minus (those of Dm A1)/(i h).
 *
 * That costs ~15k flops per axis: too much per output time. The results are polynomials on
 * the unit sphere, so they are computed once, at init, on a grid and stored as such:
 * - Omega(mu) = A_y/nu and W(mu) = A_z/nu^2 at K = (nu, 0, mu) (A = A1 + A2) have degree
 *   <= 11: Chebyshev interpolation on 16 nodes (hs_rates evaluates it by Clenshaw);
 * - U~(K~) = U1(K~, 0) + U2(K~, 0) (the Earth-frame periodic terms, U(K, tau) =
 *   R3(tau) U~(R3(-tau) K)) has degree <= 13 in K~: on the sphere each component is
 *   sum_a w^a P_a(Z) + sum_a wb^a P_-a(Z), w = X + iY, deg P_a <= 13 - |a|. The DFT over 28
 *   azimuths on 14 circles of latitude (Chebyshev nodes in Z) gives nu^|a| P_a(Z_k)
 *   exactly; P_a is interpolated on the 14 - |a| circles nearest the equator (largest nu).
 *   hs_u evaluates U~ from these coefficients: ~1.3k flops.
 * For two harmonics this is the generated polynomial form of second_order_terms.c to
 * rounding (a test).
 */
#include <math.h>
#include <string.h>

#include "compensation.h"

#define TWO_PI 6.283185307179586

/* ---- the construction at a frozen axis ------------------------------------------------ */

/* A, B and dA/dc, dB/dc (Clenshaw for the values, the recurrence of U_j' for the slopes). */
static void factors(const HarmonicSecond *hs, double c, double *a, double *b, double *da, double *db) {
    double u_prev = 0.0, u = 1.0, du_prev = 0.0, du = 0.0;
    double sa = 0.0, sb = 0.0, sda = 0.0, sdb = 0.0;
    for (int j = 0; j < HS_HARMONICS; j++) {
        sa += hs->alpha[j] * u;
        sb += hs->beta[j] * u;
        sda += hs->alpha[j] * du;
        sdb += hs->beta[j] * du;
        const double un = 2.0 * c * u - u_prev, dun = 2.0 * u + 2.0 * c * du - du_prev;
        u_prev = u;
        u = un;
        du_prev = du;
        du = dun;
    }
    *a = sa;
    *b = sb;
    *da = sda;
    *db = sdb;
}

static void cross(const double x[3], const double y[3], double out[3]) {
    out[0] = x[1] * y[2] - x[2] * y[1];
    out[1] = x[2] * y[0] - x[0] * y[2];
    out[2] = x[0] * y[1] - x[1] * y[0];
}

/* m(K, tau_s) and the Jacobian of m in K (3 x 3, row-major) at sample s. */
static void torque_and_jacobian(const HarmonicSecond *hs, const double K[3], int s, double m[3], double J[9]) {
    const double up[3] = {hs->cos_lat * hs->cos_tab[s], hs->cos_lat * hs->sin_tab[s], hs->sin_lat};
    const double c = K[0] * up[0] + K[1] * up[1] + K[2] * up[2];
    double a, b, da, db, uxk[3];
    factors(hs, c, &a, &b, &da, &db);
    cross(up, K, uxk);
    for (int i = 0; i < 3; i++) m[i] = a * uxk[i] + b * (up[i] - c * K[i]);
    /* D m v = dA (up.v)(up x K) + A up x v + dB (up.v)(up - c K) + B (-c v - K (up.v)) */
    const double upx[9] = {0.0, -up[2], up[1], up[2], 0.0, -up[0], -up[1], up[0], 0.0}; /* up x . */
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            J[3 * i + j] = (da * uxk[i] + db * (up[i] - c * K[i]) - b * K[i]) * up[j] + a * upx[3 * i + j] -
                           (i == j ? b * c : 0.0);
}

/* Fourier coefficients X_h (h = 0 ... HS_SAMPLES/2 - 1) of the 3-vector samples x[s][3]. */
static void dft3(const HarmonicSecond *hs, double x[HS_SAMPLES][3], double re[HS_SAMPLES / 2][3],
                 double im[HS_SAMPLES / 2][3]) {
    for (int h = 0; h < HS_SAMPLES / 2; h++) {
        double r[3] = {0.0, 0.0, 0.0}, q[3] = {0.0, 0.0, 0.0};
        for (int s = 0; s < HS_SAMPLES; s++) {
            const int idx = (h * s) % HS_SAMPLES;
            const double cs = hs->cos_tab[idx], sn = hs->sin_tab[idx];
            for (int i = 0; i < 3; i++) {
                r[i] += x[s][i] * cs;
                q[i] -= x[s][i] * sn;
            }
        }
        for (int i = 0; i < 3; i++) {
            re[h][i] = r[i] / HS_SAMPLES;
            im[h][i] = q[i] / HS_SAMPLES;
        }
    }
}

/* U1(K, 0), U2(K, 0), A1(K), A2(K) of the construction at the frozen axis K. */
static void hs_spectral(const HarmonicSecond *hs, const double K[3], double U1[3], double U2[3], double A1[3],
                        double A2[3]) {
    enum { H = HS_SAMPLES / 2 };
    double m[HS_SAMPLES][3], J[HS_SAMPLES][9], u1[HS_SAMPLES][3], g[HS_SAMPLES][3], ju[HS_SAMPLES][3];
    double mr[H][3], mi[H][3], gr[H][3], gi[H][3], ir[H][3], ii[H][3];
    for (int s = 0; s < HS_SAMPLES; s++) torque_and_jacobian(hs, K, s, m[s], J[s]);
    dft3(hs, m, mr, mi);
    /* u1 at the samples: 2 sum_h (Re X_h sin(h tau) + Im X_h cos(h tau))/h */
    for (int s = 0; s < HS_SAMPLES; s++) {
        for (int i = 0; i < 3; i++) u1[s][i] = 0.0;
        for (int h = 1; h < H; h++) {
            const int idx = (h * s) % HS_SAMPLES;
            for (int i = 0; i < 3; i++)
                u1[s][i] += 2.0 * (mr[h][i] * hs->sin_tab[idx] + mi[h][i] * hs->cos_tab[idx]) / h;
        }
    }
    for (int i = 0; i < 3; i++) A1[i] = mr[0][i];
    for (int s = 0; s < HS_SAMPLES; s++)
        for (int i = 0; i < 3; i++) {
            g[s][i] = J[s][3 * i] * A1[0] + J[s][3 * i + 1] * A1[1] + J[s][3 * i + 2] * A1[2];
            ju[s][i] = J[s][3 * i] * u1[s][0] + J[s][3 * i + 1] * u1[s][1] + J[s][3 * i + 2] * u1[s][2];
        }
    dft3(hs, g, gr, gi);
    dft3(hs, ju, ir, ii);
    /* I_h = (Dm U1)_h - (Dm A1)_h/(i h): (x + iy)/(ih) = y/h - i x/h */
    for (int h = 1; h < H; h++)
        for (int i = 0; i < 3; i++) {
            ir[h][i] -= gi[h][i] / h;
            ii[h][i] += gr[h][i] / h;
        }
    for (int i = 0; i < 3; i++) {
        A2[i] = ir[0][i];
        double s1 = 0.0, s2 = 0.0;
        for (int h = 1; h < H; h++) {
            s1 += 2.0 * mi[h][i] / h;
            s2 += 2.0 * ii[h][i] / h;
        }
        U1[i] = s1;
        U2[i] = s2;
    }
}

/* ---- small dense solve (interpolation at init) ---------------------------------------- */

/* Solve V x = y (n x n, row-major, partial pivoting), complex right-hand side (yr, yi). */
static void solve(int n, double *V, double *yr, double *yi) {
    for (int col = 0; col < n; col++) {
        int piv = col;
        for (int r = col + 1; r < n; r++)
            if (fabs(V[r * n + col]) > fabs(V[piv * n + col])) piv = r;
        if (piv != col) {
            for (int k = 0; k < n; k++) {
                const double t = V[col * n + k];
                V[col * n + k] = V[piv * n + k];
                V[piv * n + k] = t;
            }
            double t = yr[col];
            yr[col] = yr[piv];
            yr[piv] = t;
            t = yi[col];
            yi[col] = yi[piv];
            yi[piv] = t;
        }
        for (int r = col + 1; r < n; r++) {
            const double f = V[r * n + col] / V[col * n + col];
            for (int k = col; k < n; k++) V[r * n + k] -= f * V[col * n + k];
            yr[r] -= f * yr[col];
            yi[r] -= f * yi[col];
        }
    }
    for (int r = n - 1; r >= 0; r--) {
        for (int k = r + 1; k < n; k++) {
            yr[r] -= V[r * n + k] * yr[k];
            yi[r] -= V[r * n + k] * yi[k];
        }
        yr[r] /= V[r * n + r];
        yi[r] /= V[r * n + r];
    }
}

/* ---- the API -------------------------------------------------------------------------- */

void harmonic_second_init(HarmonicSecond *hs, const DriftEstimate *p) {
    memset(hs, 0, sizeof *hs);
    double m1[6], m2[6];
    drift_estimate_harmonics(p, m1, m2);
    for (int j = 0; j < HS_HARMONICS; j++) {
        const double sign = j % 2 == 0 ? 1.0 : -1.0;
        hs->alpha[j] = sign * m1[j];
        hs->beta[j] = sign * m2[j];
    }
    hs->sin_lat = sin(p->latitude);
    hs->cos_lat = cos(p->latitude);
    for (int s = 0; s < HS_SAMPLES; s++) {
        hs->cos_tab[s] = cos(TWO_PI * s / HS_SAMPLES);
        hs->sin_tab[s] = sin(TWO_PI * s / HS_SAMPLES);
    }
    /* Omega, W: Chebyshev interpolation on HS_RATE_NODES nodes */
    double om[HS_RATE_NODES], w[HS_RATE_NODES];
    for (int k = 0; k < HS_RATE_NODES; k++) {
        const double x = cos(TWO_PI * 0.5 * (k + 0.5) / HS_RATE_NODES), nu = sqrt(1.0 - x * x);
        const double K[3] = {nu, 0.0, x};
        double U1[3], U2[3], A1[3], A2[3];
        hs_spectral(hs, K, U1, U2, A1, A2);
        om[k] = (A1[1] + A2[1]) / nu;
        w[k] = (A1[2] + A2[2]) / (nu * nu);
    }
    for (int j = 0; j < HS_RATE_NODES; j++) {
        double so = 0.0, sw = 0.0;
        for (int k = 0; k < HS_RATE_NODES; k++) {
            const double t = cos(TWO_PI * 0.5 * j * (k + 0.5) / HS_RATE_NODES);
            so += om[k] * t;
            sw += w[k] * t;
        }
        hs->omega_cheb[j] = (j == 0 ? 1.0 : 2.0) * so / HS_RATE_NODES;
        hs->w_cheb[j] = (j == 0 ? 1.0 : 2.0) * sw / HS_RATE_NODES;
    }
    /* U~: DFT in the azimuth on HS_Z_NODES circles, interpolation in Z */
    enum { NA = 2 * HS_DEGREE + 1, NPHI = 2 * HS_DEGREE + 2 };
    double zk[HS_Z_NODES], nuk[HS_Z_NODES];
    double fw_re[HS_Z_NODES][NA], fw_im[HS_Z_NODES][NA], fz_re[HS_Z_NODES][HS_DEGREE + 1],
        fz_im[HS_Z_NODES][HS_DEGREE + 1];
    for (int k = 0; k < HS_Z_NODES; k++) {
        zk[k] = cos(TWO_PI * 0.5 * (k + 0.5) / HS_Z_NODES);
        nuk[k] = sqrt(1.0 - zk[k] * zk[k]);
        double uw_re[NPHI], uw_im[NPHI], uz[NPHI];
        for (int l = 0; l < NPHI; l++) {
            const double phi = TWO_PI * l / NPHI;
            const double K[3] = {nuk[k] * cos(phi), nuk[k] * sin(phi), zk[k]};
            double U1[3], U2[3], A1[3], A2[3];
            hs_spectral(hs, K, U1, U2, A1, A2);
            uw_re[l] = U1[0] + U2[0];
            uw_im[l] = U1[1] + U2[1];
            uz[l] = U1[2] + U2[2];
        }
        for (int a = -HS_DEGREE; a <= HS_DEGREE; a++) {
            double sr = 0.0, si = 0.0, zr = 0.0, zi = 0.0;
            for (int l = 0; l < NPHI; l++) {
                const double phi = TWO_PI * l / NPHI * a;
                const double cs = cos(phi), sn = sin(phi);
                /* (uw_re + i uw_im) e^{-i a phi} */
                sr += uw_re[l] * cs + uw_im[l] * sn;
                si += uw_im[l] * cs - uw_re[l] * sn;
                zr += uz[l] * cs;
                zi -= uz[l] * sn;
            }
            /* divide by nu^|a| */
            const double scale = 1.0 / (NPHI * pow(nuk[k], fabs((double)a)));
            fw_re[k][a + HS_DEGREE] = sr * scale;
            fw_im[k][a + HS_DEGREE] = si * scale;
            if (a >= 0) {
                fz_re[k][a] = zr * scale;
                fz_im[k][a] = zi * scale;
            }
        }
    }
    /* the nodes by distance from the equator: the first n are used for degree n - 1 */
    int order[HS_Z_NODES];
    for (int k = 0; k < HS_Z_NODES; k++) order[k] = k;
    for (int i = 1; i < HS_Z_NODES; i++)
        for (int j = i; j > 0 && fabs(zk[order[j]]) < fabs(zk[order[j - 1]]); j--) {
            const int t = order[j];
            order[j] = order[j - 1];
            order[j - 1] = t;
        }
    int offset_w = 0, offset_z = 0;
    for (int a = -HS_DEGREE; a <= HS_DEGREE; a++) {
        const int n = HS_DEGREE + 1 - (a < 0 ? -a : a);
        double V[HS_Z_NODES * HS_Z_NODES], yr[HS_Z_NODES], yi[HS_Z_NODES];
        for (int pass = 0; pass < (a >= 0 ? 2 : 1); pass++) {
            for (int r = 0; r < n; r++) {
                const int k = order[r];
                double zp = 1.0;
                for (int c = 0; c < n; c++) {
                    V[r * n + c] = zp;
                    zp *= zk[k];
                }
                yr[r] = pass == 0 ? fw_re[k][a + HS_DEGREE] : fz_re[k][a];
                yi[r] = pass == 0 ? fw_im[k][a + HS_DEGREE] : fz_im[k][a];
            }
            solve(n, V, yr, yi);
            double *dst_re = pass == 0 ? hs->pw_re + offset_w : hs->pz_re + offset_z;
            double *dst_im = pass == 0 ? hs->pw_im + offset_w : hs->pz_im + offset_z;
            for (int c = 0; c < n; c++) {
                dst_re[c] = yr[c];
                dst_im[c] = yi[c];
            }
        }
        offset_w += n;
        if (a >= 0) offset_z += n;
    }
}

void hs_rates(const HarmonicSecond *hs, double mu, double *omega, double *w) {
    /* Clenshaw for sum' c_j T_j(mu) */
    double bo1 = 0.0, bo2 = 0.0, bw1 = 0.0, bw2 = 0.0;
    for (int j = HS_RATE_NODES - 1; j >= 1; j--) {
        const double bo = hs->omega_cheb[j] + 2.0 * mu * bo1 - bo2;
        const double bw = hs->w_cheb[j] + 2.0 * mu * bw1 - bw2;
        bo2 = bo1;
        bo1 = bo;
        bw2 = bw1;
        bw1 = bw;
    }
    *omega = hs->omega_cheb[0] + mu * bo1 - bo2;
    *w = hs->w_cheb[0] + mu * bw1 - bw2;
}

void hs_u(const HarmonicSecond *hs, const double Kt[3], double U[3]) {
    const double z = Kt[2];
    double pr[HS_DEGREE + 1], pi[HS_DEGREE + 1]; /* w^a */
    pr[0] = 1.0;
    pi[0] = 0.0;
    for (int a = 1; a <= HS_DEGREE; a++) {
        pr[a] = pr[a - 1] * Kt[0] - pi[a - 1] * Kt[1];
        pi[a] = pr[a - 1] * Kt[1] + pi[a - 1] * Kt[0];
    }
    double wr = 0.0, wi = 0.0, zz = 0.0;
    int offset_w = 0, offset_z = 0;
    for (int a = -HS_DEGREE; a <= HS_DEGREE; a++) {
        const int abs_a = a < 0 ? -a : a, n = HS_DEGREE + 1 - abs_a;
        const double *cr = hs->pw_re + offset_w, *ci = hs->pw_im + offset_w;
        double qr = cr[n - 1], qi = ci[n - 1];
        for (int c = n - 2; c >= 0; c--) {
            qr = qr * z + cr[c];
            qi = qi * z + ci[c];
        }
        /* times w^a (a >= 0) or wb^|a| = conj(w^|a|) */
        const double er = pr[abs_a], ei = a >= 0 ? pi[abs_a] : -pi[abs_a];
        wr += qr * er - qi * ei;
        wi += qr * ei + qi * er;
        offset_w += n;
        if (a >= 0) {
            const double *dr = hs->pz_re + offset_z, *di = hs->pz_im + offset_z;
            double sr = dr[n - 1], si = di[n - 1];
            for (int c = n - 2; c >= 0; c--) {
                sr = sr * z + dr[c];
                si = si * z + di[c];
            }
            /* U_z is real: P_-a = conj(P_a), so the a and -a terms give 2 Re(P_a w^a) */
            zz += (a == 0 ? 1.0 : 2.0) * (sr * er - si * ei);
            offset_z += n;
        }
    }
    U[0] = wr;
    U[1] = wi;
    U[2] = zz;
}
