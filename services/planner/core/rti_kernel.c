/* Gauss-Newton SQP / real-time iteration for the NLP (13), with a structured primal-dual
 * interior-point QP solver (Mehrotra predictor-corrector, Riccati recursion, O(N)).
 *
 * Included after the CasADi-generated stage function STAGE_FUN(x_k, u_k, p_k) ->
 *   (f(x_k,u_k) [3], df/dz [3x8], phi [2], dphi/dz [2x8], ineq [NI], dineq/dz [NI x 8], e_k [3])
 * with z_k = (x_k, u^R_k, u^H_k, delta_k); CasADi matrices are column-major.
 *
 * The linearised phi = 0 rows are used to eliminate du^H exactly,
 *   du^H = -(dphi/du^H)^-1 (phi + dphi/dx dx)   (dphi/du^H invertible, as (17) assumes),
 * leaving stage variables zt = (dx, du^R, d delta) (3 + 3) with dynamics and inequalities
 * only. Nothing is approximated: the QP solved is the Gauss-Newton QP of (13).
 */
#include <math.h>
#include <string.h>
#include <stdlib.h>

#define NZ 8
#define NT 6
#define MAXN 400
#define MAXI 64

typedef struct {
  double Q[NT * NT], q[NT], A[9], B[9], b[3], C[MAXI * NT], d[MAXI];
  int m;                                   /* inequality rows in use */
  double S[NZ * NT], s0[NZ];               /* z = S zt + s0 */
  double z[NT], s[MAXI], lam[MAXI];        /* QP iterate */
  double dz[NT], ds[MAXI], dl[MAXI];
  double Hh[NT * NT], gh[NT];              /* condensed Hessian / gradient of the Newton system */
  double Lu[9], K[9], kff[3], Rux[9], P[9], p[3];
} Stage;

static Stage ST[MAXN];
static double XN[3], DXN[3], QN[9], qN[3], PN[9], pN[3];

static int chol3(const double *M, double *L) { /* L lower, row-major */
  double a = M[0];
  if (a <= 0) return -1;
  L[0] = sqrt(a); L[1] = L[2] = 0;
  L[3] = M[3] / L[0];
  a = M[4] - L[3] * L[3];
  if (a <= 0) return -1;
  L[4] = sqrt(a); L[5] = 0;
  L[6] = M[6] / L[0];
  L[7] = (M[7] - L[6] * L[3]) / L[4];
  a = M[8] - L[6] * L[6] - L[7] * L[7];
  if (a <= 0) return -1;
  L[8] = sqrt(a);
  return 0;
}
static void cholsolve3(const double *L, double *v) { /* solve L L^T y = v in place */
  v[0] /= L[0];
  v[1] = (v[1] - L[3] * v[0]) / L[4];
  v[2] = (v[2] - L[6] * v[0] - L[7] * v[1]) / L[8];
  v[2] /= L[8];
  v[1] = (v[1] - L[7] * v[2]) / L[4];
  v[0] = (v[0] - L[3] * v[1] - L[6] * v[2]) / L[0];
}

/* Riccati factorisation for the current Hh (all stages), terminal Hessian QN. */
static int riccati_factor(int N) {
  double P[9];
  memcpy(P, QN, sizeof P);
  memcpy(PN, QN, sizeof P);
  for (int k = N - 1; k >= 0; --k) {
    Stage *t = &ST[k];
    double PA[9], PB[9], Ruu[9];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double sa = 0, sb = 0;
        for (int l = 0; l < 3; ++l) { sa += P[i * 3 + l] * t->A[l * 3 + j]; sb += P[i * 3 + l] * t->B[l * 3 + j]; }
        PA[i * 3 + j] = sa; PB[i * 3 + j] = sb;
      }
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double ru = t->Hh[(3 + i) * NT + 3 + j], rx = t->Hh[(3 + i) * NT + j];
        for (int l = 0; l < 3; ++l) { ru += t->B[l * 3 + i] * PB[l * 3 + j]; rx += t->B[l * 3 + i] * PA[l * 3 + j]; }
        Ruu[i * 3 + j] = ru; t->Rux[i * 3 + j] = rx;
      }
    /* tiny relative regularisation against round-off when lam/s is huge near the solution */
    double tr = Ruu[0] + Ruu[4] + Ruu[8];
    for (int i = 0; i < 3; ++i) Ruu[i * 4] += 1e-13 * tr;
    if (chol3(Ruu, t->Lu)) {
      for (int i = 0; i < 3; ++i) Ruu[i * 4] += 1e-8 * tr;
      if (chol3(Ruu, t->Lu)) return -1;
    }
    for (int j = 0; j < 3; ++j) {
      double col[3] = {t->Rux[0 * 3 + j], t->Rux[1 * 3 + j], t->Rux[2 * 3 + j]};
      cholsolve3(t->Lu, col);
      for (int i = 0; i < 3; ++i) t->K[i * 3 + j] = -col[i];
    }
    double Pn[9];
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        double v = t->Hh[i * NT + j];
        for (int l = 0; l < 3; ++l) v += t->A[l * 3 + i] * PA[l * 3 + j] + t->Rux[l * 3 + i] * t->K[l * 3 + j];
        Pn[i * 3 + j] = v;
      }
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < i; ++j) { double v = 0.5 * (Pn[i * 3 + j] + Pn[j * 3 + i]); Pn[i * 3 + j] = Pn[j * 3 + i] = v; }
    memcpy(t->P, Pn, sizeof Pn);
    memcpy(P, Pn, sizeof P);
  }
  return 0;
}

/* Gradient pass + forward rollout: dz of every stage and DXN, for gradients gh and gN. */
static void riccati_solve(int N, const double *gN) {
  double p[3] = {gN[0], gN[1], gN[2]};
  const double *P = PN;
  for (int k = N - 1; k >= 0; --k) {
    Stage *t = &ST[k];
    /* ru = gu + B^T (p), (no affine dynamics term: iterates stay dynamically feasible) */
    double ru[3];
    for (int i = 0; i < 3; ++i) {
      double v = t->gh[3 + i];
      for (int l = 0; l < 3; ++l) v += t->B[l * 3 + i] * p[l];
      ru[i] = v;
    }
    double kf[3] = {ru[0], ru[1], ru[2]};
    cholsolve3(t->Lu, kf);
    for (int i = 0; i < 3; ++i) t->kff[i] = -kf[i];
    double pn[3];
    for (int i = 0; i < 3; ++i) {
      double v = t->gh[i];
      for (int l = 0; l < 3; ++l) v += t->A[l * 3 + i] * p[l] + t->Rux[l * 3 + i] * t->kff[l];
      pn[i] = v;
    }
    memcpy(p, pn, sizeof p);
    (void)P;
  }
  double dx[3] = {0, 0, 0};
  for (int k = 0; k < N; ++k) {
    Stage *t = &ST[k];
    double du[3];
    for (int i = 0; i < 3; ++i) {
      double v = t->kff[i];
      for (int l = 0; l < 3; ++l) v += t->K[i * 3 + l] * dx[l];
      du[i] = v;
    }
    for (int i = 0; i < 3; ++i) { t->dz[i] = dx[i]; t->dz[3 + i] = du[i]; }
    double nx[3];
    for (int i = 0; i < 3; ++i) {
      double v = 0;
      for (int l = 0; l < 3; ++l) v += t->A[i * 3 + l] * dx[l] + t->B[i * 3 + l] * du[l];
      nx[i] = v;
    }
    memcpy(dx, nx, sizeof dx);
  }
  memcpy(DXN, dx, sizeof dx);
}

/* Build Hh = Q + C^T D C and gh = Q z + q - C^T lam + C^T ((rc + lam rp) / s). */
static void newton_system(int N, const double *rc_all, int factor) {
  int off = 0;
  for (int k = 0; k < N; ++k) {
    Stage *t = &ST[k];
    if (factor) memcpy(t->Hh, t->Q, sizeof t->Q);
    for (int i = 0; i < NT; ++i) {
      double v = t->q[i];
      for (int j = 0; j < NT; ++j) v += t->Q[i * NT + j] * t->z[j];
      t->gh[i] = v;
    }
    for (int r = 0; r < t->m; ++r) {
      const double *c = &t->C[r * NT];
      double cz = 0;
      for (int j = 0; j < NT; ++j) cz += c[j] * t->z[j];
      double rp = cz - t->d[r] - t->s[r];
      double coef = -t->lam[r] + (rc_all[off + r] + t->lam[r] * rp) / t->s[r];
      for (int i = 0; i < NT; ++i) t->gh[i] += c[i] * coef;
      if (factor) {
        double D = t->lam[r] / t->s[r];
        for (int i = 0; i < NT; ++i) {
          double ci = c[i] * D;
          if (ci == 0.0) continue;
          for (int j = 0; j < NT; ++j) t->Hh[i * NT + j] += ci * c[j];
        }
      }
    }
    off += t->m;
  }
}

static void recover_duals(int N, const double *rc_all) {
  int off = 0;
  for (int k = 0; k < N; ++k) {
    Stage *t = &ST[k];
    for (int r = 0; r < t->m; ++r) {
      const double *c = &t->C[r * NT];
      double cz = 0, cdz = 0;
      for (int j = 0; j < NT; ++j) { cz += c[j] * t->z[j]; cdz += c[j] * t->dz[j]; }
      double rp = cz - t->d[r] - t->s[r];
      t->ds[r] = cdz + rp;
      t->dl[r] = -(rc_all[off + r] + t->lam[r] * t->ds[r]) / t->s[r];
    }
    off += t->m;
  }
}

static double max_step(int N) {
  double a = 1.0;
  for (int k = 0; k < N; ++k) {
    Stage *t = &ST[k];
    for (int r = 0; r < t->m; ++r) {
      if (t->ds[r] < 0) { double v = -t->s[r] / t->ds[r]; if (v < a) a = v; }
      if (t->dl[r] < 0) { double v = -t->lam[r] / t->dl[r]; if (v < a) a = v; }
    }
  }
  return a;
}

static double RC[MAXN * MAXI];

/* Solve the condensed QP; returns iterations (negative on failure). */
static int qp_ip(int N, int max_iter, double tol) {
  int mtot = 0;
  /* primal init: zt = 0, dx rolled out through the affine dynamics */
  double dx[3] = {0, 0, 0};
  for (int k = 0; k < N; ++k) {
    Stage *t = &ST[k];
    for (int i = 0; i < 3; ++i) t->z[i] = dx[i];
    t->z[3] = t->z[4] = t->z[5] = 0;
    double nx[3];
    for (int i = 0; i < 3; ++i) {
      double v = t->b[i];
      for (int l = 0; l < 3; ++l) v += t->A[i * 3 + l] * dx[l];
      nx[i] = v;
    }
    memcpy(dx, nx, sizeof dx);
    for (int r = 0; r < t->m; ++r) {
      double cz = 0;
      for (int j = 0; j < NT; ++j) cz += t->C[r * NT + j] * t->z[j];
      double res = cz - t->d[r];
      t->s[r] = res > 1e-2 ? res : 1e-2;
      t->lam[r] = 1e-2 / t->s[r] > 1e-4 ? 1e-2 / t->s[r] : 1e-4;
      if (res < 1e-2) t->lam[r] = 1.0;
    }
    mtot += t->m;
  }
  memcpy(XN, dx, sizeof dx);
  if (mtot == 0) mtot = 1;
  int it;
  for (it = 1; it <= max_iter; ++it) {
    double mu = 0, rpmax = 0;
    int off = 0;
    for (int k = 0; k < N; ++k) {
      Stage *t = &ST[k];
      for (int r = 0; r < t->m; ++r) {
        mu += t->s[r] * t->lam[r];
        RC[off + r] = t->s[r] * t->lam[r];
        double cz = 0;
        for (int j = 0; j < NT; ++j) cz += t->C[r * NT + j] * t->z[j];
        double rp = fabs(cz - t->d[r] - t->s[r]);
        if (rp > rpmax) rpmax = rp;
      }
      off += t->m;
    }
    mu /= mtot;
    /* predictor */
    newton_system(N, RC, 1);
    double gN[3];
    for (int i = 0; i < 3; ++i) {
      double v = qN[i];
      for (int j = 0; j < 3; ++j) v += QN[i * 3 + j] * XN[j];
      gN[i] = v;
    }
    if (riccati_factor(N)) return -it;
    riccati_solve(N, gN);
    recover_duals(N, RC);
    double aff = max_step(N);
    double mu_aff = 0;
    for (int k = 0; k < N; ++k) {
      Stage *t = &ST[k];
      for (int r = 0; r < t->m; ++r) mu_aff += (t->s[r] + aff * t->ds[r]) * (t->lam[r] + aff * t->dl[r]);
    }
    mu_aff /= mtot;
    double sigma = mu > 0 ? pow(mu_aff / mu, 3) : 0;
    if (sigma > 1) sigma = 1;
    off = 0;
    for (int k = 0; k < N; ++k) {
      Stage *t = &ST[k];
      for (int r = 0; r < t->m; ++r) RC[off + r] = t->s[r] * t->lam[r] + t->ds[r] * t->dl[r] - sigma * mu;
      off += t->m;
    }
    newton_system(N, RC, 0);
    riccati_solve(N, gN);
    recover_duals(N, RC);
    double a = max_step(N);
    a = a < 1.0 ? 0.995 * a : 1.0;
    double stepmax = 0;
    for (int k = 0; k < N; ++k) {
      Stage *t = &ST[k];
      for (int i = 0; i < NT; ++i) { t->z[i] += a * t->dz[i]; if (fabs(a * t->dz[i]) > stepmax) stepmax = fabs(a * t->dz[i]); }
      for (int r = 0; r < t->m; ++r) { t->s[r] += a * t->ds[r]; t->lam[r] += a * t->dl[r]; }
    }
    for (int i = 0; i < 3; ++i) XN[i] += a * DXN[i];
    if (mu < tol && rpmax < tol && stepmax < 1e3 * tol) break;
    if (it == max_iter) return -it;
  }
  return it;
}

static double wrap(double a) { return a - 2.0 * M_PI * floor((a + M_PI) / (2.0 * M_PI)); }

/* weights: q[3], p[3], r[2], rh[2], wslack, vmax, wmax */
static int eval_stage(const double *x, const double *u, const double *pk, double *out) {
  static casadi_int iw[STAGE_IW > 0 ? STAGE_IW : 1];
  static casadi_real wk[STAGE_W > 0 ? STAGE_W : 1];
  const casadi_real *arg[3] = {x, u, pk};
  casadi_real *res[7] = {out, out + 3, out + 27, out + 29, out + 45, out + 45 + NIN, out + 45 + 9 * NIN};
  return STAGE_FUN(arg, res, iw, wk, 0);
}
#define NOUT (48 + 9 * NIN)

static double OUT[MAXN][NOUT > 1 ? NOUT : 1];

/* One or more GN-SQP iterations. w: stage-wise [x0 u0 ... xN] (in/out). pc: common stage
 * parameters (theta, goal, lam, obstacles, active) of length npc; xref: 3 (N+1).
 * active_rows: NIN mask (1 = live inequality). info: [qp_iters, violation, step, status]. */
int rti_iterate(int N, int npc, const double *pc, const double *xref, const double *x0,
                const double *weights, const int *active_rows, double *w, int sqp_iters,
                int qp_max_iter, double qp_tol, double step_tol, double *info) {
  if (N > MAXN || NIN + 4 > MAXI) return -100;
  double pk[256];
  if (npc + 3 > 256) return -101;
  memcpy(pk, pc, sizeof(double) * npc);
  const double *qw = weights, *pw = weights + 3, *rw = weights + 6, *hw = weights + 8;
  double ws = weights[10], vmax = weights[11], wmax = weights[12], reg = weights[13], regu = weights[14];
  int qp_total = 0, status = 0;
  double step = 0;
  memcpy(w, x0, 3 * sizeof(double));
  for (int sq = 0; sq < sqp_iters; ++sq) {
    for (int k = 0; k < N; ++k) {
      memcpy(pk + npc, xref + 3 * k, 3 * sizeof(double));
      if (eval_stage(w + k * 8, w + k * 8 + 3, pk, OUT[k])) return -102;
    }
    for (int k = 0; k < N; ++k) {
      Stage *t = &ST[k];
      const double *o = OUT[k];
      const double *fv = o, *Jf = o + 3, *ph = o + 27, *Jp = o + 29, *gi = o + 45, *Jg = o + 45 + NIN, *e = o + 45 + 9 * NIN;
      const double *zk = w + k * 8, *xk1 = w + (k + 1) * 8;
      /* column-major J(i, j) = J[j * rows + i] */
      double a11 = Jp[5 * 2 + 0], a12 = Jp[6 * 2 + 0], a21 = Jp[5 * 2 + 1], a22 = Jp[6 * 2 + 1];
      double det = a11 * a22 - a12 * a21;
      if (fabs(det) < 1e-12) return -103;
      double inv[4] = {a22 / det, -a12 / det, -a21 / det, a11 / det};
      static const int other[6] = {0, 1, 2, 3, 4, 7};
      memset(t->S, 0, sizeof t->S);
      memset(t->s0, 0, sizeof t->s0);
      for (int j = 0; j < 6; ++j) t->S[other[j] * NT + j] = 1.0;
      for (int j = 0; j < 6; ++j) {
        double c0 = Jp[other[j] * 2 + 0], c1 = Jp[other[j] * 2 + 1];
        t->S[5 * NT + j] = -(inv[0] * c0 + inv[1] * c1);
        t->S[6 * NT + j] = -(inv[2] * c0 + inv[3] * c1);
      }
      t->s0[5] = -(inv[0] * ph[0] + inv[1] * ph[1]);
      t->s0[6] = -(inv[2] * ph[0] + inv[3] * ph[1]);
      double Hd[8] = {2 * qw[0] + reg, 2 * qw[1] + reg, 2 * qw[2] + reg, 2 * rw[0] + regu, 2 * rw[1] + regu, 2 * hw[0] + regu, 2 * hw[1] + regu, 2 * ws};
      double gf[8] = {2 * qw[0] * e[0], 2 * qw[1] * e[1], 2 * qw[2] * e[2], 2 * rw[0] * zk[3], 2 * rw[1] * zk[4],
                      2 * hw[0] * zk[5], 2 * hw[1] * zk[6], 2 * ws * zk[7]};
      for (int i = 0; i < NT; ++i)
        for (int j = 0; j < NT; ++j) {
          double v = 0;
          for (int l = 0; l < NZ; ++l) v += t->S[l * NT + i] * Hd[l] * t->S[l * NT + j];
          t->Q[i * NT + j] = v;
        }
      for (int i = 0; i < NT; ++i) {
        double v = 0;
        for (int l = 0; l < NZ; ++l) v += t->S[l * NT + i] * (Hd[l] * t->s0[l] + gf[l]);
        t->q[i] = v;
      }
      /* dynamics: dx+ = Jf (S zt + s0) + f - x_{k+1} */
      for (int i = 0; i < 3; ++i) {
        double bv = fv[i] - xk1[i];
        for (int l = 0; l < NZ; ++l) bv += Jf[l * 3 + i] * t->s0[l];
        t->b[i] = bv;
        for (int j = 0; j < NT; ++j) {
          double v = 0;
          for (int l = 0; l < NZ; ++l) v += Jf[l * 3 + i] * t->S[l * NT + j];
          if (j < 3) t->A[i * 3 + j] = v; else t->B[i * 3 + j - 3] = v;
        }
      }
      int m = 0;
      for (int r = 0; r < NIN; ++r) {
        if (!active_rows[r]) continue;
        double dv = -gi[r];
        for (int l = 0; l < NZ; ++l) dv -= Jg[l * NIN + r] * t->s0[l];
        for (int j = 0; j < NT; ++j) {
          double v = 0;
          for (int l = 0; l < NZ; ++l) v += Jg[l * NIN + r] * t->S[l * NT + j];
          t->C[m * NT + j] = v;
        }
        t->d[m] = dv;
        ++m;
      }
      /* |u^R| box: du_R >= -vmax - u_R, -du_R >= u_R - vmax */
      double lim[2] = {vmax, wmax};
      for (int i = 0; i < 2; ++i) {
        memset(&t->C[m * NT], 0, NT * sizeof(double));
        t->C[m * NT + 3 + i] = 1.0; t->d[m] = -lim[i] - zk[3 + i]; ++m;
        memset(&t->C[m * NT], 0, NT * sizeof(double));
        t->C[m * NT + 3 + i] = -1.0; t->d[m] = zk[3 + i] - lim[i]; ++m;
      }
      t->m = m;
    }
    /* terminal */
    const double *xN = w + N * 8;
    const double *rN = xref + 3 * N;
    double eN[3] = {xN[0] - rN[0], xN[1] - rN[1], wrap(xN[2] - rN[2])};
    memset(QN, 0, sizeof QN);
    for (int i = 0; i < 3; ++i) { QN[i * 4] = 2 * pw[i] + reg; qN[i] = 2 * pw[i] * eN[i]; }
    int its = qp_ip(N, qp_max_iter, qp_tol);
    if (its < 0) { qp_total += -its; status = 1; break; }
    qp_total += its;
    step = 0;
    for (int k = 0; k < N; ++k) {
      Stage *t = &ST[k];
      double *zk = w + k * 8;
      for (int l = 0; l < NZ; ++l) {
        double v = t->s0[l];
        for (int j = 0; j < NT; ++j) v += t->S[l * NT + j] * t->z[j];
        if (l < 3 && k == 0) v = 0.0;
        zk[l] += v;
        if (fabs(v) > step) step = fabs(v);
      }
    }
    for (int i = 0; i < 3; ++i) { w[N * 8 + i] += XN[i]; if (fabs(XN[i]) > step) step = fabs(XN[i]); }
    if (step < step_tol) { ++sq; break; }
  }
  /* constraint violation at the new iterate */
  double viol = 0;
  for (int k = 0; k < N; ++k) {
    memcpy(pk + npc, xref + 3 * k, 3 * sizeof(double));
    if (eval_stage(w + k * 8, w + k * 8 + 3, pk, OUT[k])) return -102;
    const double *o = OUT[k];
    for (int i = 0; i < 3; ++i) { double v = fabs(o[i] - w[(k + 1) * 8 + i]); if (v > viol) viol = v; }
    for (int i = 0; i < 2; ++i) { double v = fabs(o[27 + i]); if (v > viol) viol = v; }
    for (int r = 0; r < NIN; ++r) if (active_rows[r] && -o[45 + r] > viol) viol = -o[45 + r];
    const double *zk = w + k * 8;
    if (fabs(zk[3]) - vmax > viol) viol = fabs(zk[3]) - vmax;
    if (fabs(zk[4]) - wmax > viol) viol = fabs(zk[4]) - wmax;
  }
  info[0] = qp_total; info[1] = viol; info[2] = step; info[3] = status;
  return status;
}
