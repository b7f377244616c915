/* Gauss-Newton SQP / real-time iteration for the NLP (13), with a structured primal-dual
 * interior-point QP solver (Mehrotra predictor-corrector, Riccati recursion, O(N)).
 *
 * Compiled after the CasADi-generated stage function STAGE_FUN(x_k, u_k, p_k) and the header
 * rendered by rti_layout.py (StageOut: f, df/dz, phi, dphi/dz, ineq, dineq/dz, e; the z_k
 * indices Z_*; RtiWeights; RtiInfo), with z_k = (x_k, u^R_k, u^H_k, delta_k); CasADi matrices
 * are column-major: J(i, j) = J[j * ROWS + i].
 *
 * The linearised phi = 0 rows are used to eliminate du^H exactly,
 *   du^H = -(dphi/du^H)^-1 (phi + dphi/dx dx)   (dphi/du^H invertible, as (17) assumes),
 * leaving stage variables zt = (dx, du^R, d delta) (3 + 3) with dynamics and inequalities
 * only. Nothing is approximated: the QP solved is the Gauss-Newton QP of (13).
 *
 * All state lives in an RtiContext made by rti_create(N, npc): solvers do not share memory.
 */
#include <math.h>
#include <string.h>
#include <stdlib.h>

#define NT (NZ - 2)     /* zt: dx (NX), du^R (2), d delta (1); du^H eliminated */
#define MAXI (NIN + 4)  /* inequality rows of a stage: NIN and the |u^R| box */
_Static_assert(NX == 3 && NT - NX == 3, "the Riccati recursion is written for 3 states and 3 inputs");

typedef struct {
  double Q[NT * NT], q[NT], A[9], B[9], b[3], C[MAXI * NT], d[MAXI];
  int m;                                   /* inequality rows in use */
  double S[NZ * NT], s0[NZ];               /* z = S zt + s0 */
  double z[NT], s[MAXI], lam[MAXI];        /* QP iterate */
  double dz[NT], ds[MAXI], dl[MAXI];
  double Hh[NT * NT], gh[NT];              /* condensed Hessian / gradient of the Newton system */
  double Lu[9], K[9], kff[3], Rux[9], P[9], p[3];
} Stage;

typedef struct {
  int N, npc;                              /* horizon, common stage parameters */
  Stage *st;                               /* [N] stage QPs */
  StageOut *out;                           /* [N] stage function outputs */
  double *rc;                              /* [N * MAXI] complementarity right-hand sides */
  double *pk;                              /* [npc + 3] stage parameters (common, x^ref_k) */
  double XN[3], DXN[3], QN[9], qN[3];                /* terminal stage */
  casadi_int iw[STAGE_IW > 0 ? STAGE_IW : 1];        /* stage function work */
  casadi_real wk[STAGE_W > 0 ? STAGE_W : 1];
} RtiContext;

void rti_free(RtiContext *c) {
  if (!c) return;
  free(c->st); free(c->out); free(c->rc); free(c->pk);
  free(c);
}

/* A context for horizon N and npc common stage parameters; NULL if out of memory. */
RtiContext *rti_create(int N, int npc) {
  if (N < 1 || npc < 0) return NULL;
  RtiContext *c = calloc(1, sizeof *c);
  if (!c) return NULL;
  c->N = N; c->npc = npc;
  c->st = calloc((size_t)N, sizeof *c->st);
  c->out = calloc((size_t)N, sizeof *c->out);
  c->rc = calloc((size_t)N * MAXI, sizeof *c->rc);
  c->pk = calloc((size_t)npc + 3, sizeof *c->pk);
  if (!c->st || !c->out || !c->rc || !c->pk) { rti_free(c); return NULL; }
  return c;
}

/* sizes of the shared structs, checked against the ctypes mirrors at load time */
size_t rti_sizeof_weights(void) { return sizeof(RtiWeights); }
size_t rti_sizeof_info(void) { return sizeof(RtiInfo); }
size_t rti_sizeof_stage_out(void) { return sizeof(StageOut); }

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
static int riccati_factor(RtiContext *c) {
  const int N = c->N;
  double P[9];
  memcpy(P, c->QN, sizeof P);
  for (int k = N - 1; k >= 0; --k) {
    Stage *t = &c->st[k];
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
static void riccati_solve(RtiContext *c, const double *gN) {
  const int N = c->N;
  double p[3] = {gN[0], gN[1], gN[2]};
  for (int k = N - 1; k >= 0; --k) {
    Stage *t = &c->st[k];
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
  }
  double dx[3] = {0, 0, 0};
  for (int k = 0; k < N; ++k) {
    Stage *t = &c->st[k];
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
  memcpy(c->DXN, dx, sizeof dx);
}

/* Build Hh = Q + C^T D C and gh = Q z + q - C^T lam + C^T ((rc + lam rp) / s). */
static void newton_system(RtiContext *c, const double *rc_all, int factor) {
  const int N = c->N;
  int off = 0;
  for (int k = 0; k < N; ++k) {
    Stage *t = &c->st[k];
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

static void recover_duals(RtiContext *c, const double *rc_all) {
  const int N = c->N;
  int off = 0;
  for (int k = 0; k < N; ++k) {
    Stage *t = &c->st[k];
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

static double max_step(const RtiContext *c) {
  const int N = c->N;
  double a = 1.0;
  for (int k = 0; k < N; ++k) {
    Stage *t = &c->st[k];
    for (int r = 0; r < t->m; ++r) {
      if (t->ds[r] < 0) { double v = -t->s[r] / t->ds[r]; if (v < a) a = v; }
      if (t->dl[r] < 0) { double v = -t->lam[r] / t->dl[r]; if (v < a) a = v; }
    }
  }
  return a;
}

/* Solve the condensed QP; returns iterations (negative on failure). */
static int qp_ip(RtiContext *c, int max_iter, double tol) {
  const int N = c->N;
  double *RC = c->rc;
  int mtot = 0;
  /* primal init: zt = 0, dx rolled out through the affine dynamics */
  double dx[3] = {0, 0, 0};
  for (int k = 0; k < N; ++k) {
    Stage *t = &c->st[k];
    for (int i = 0; i < 3; ++i) t->z[i] = dx[i];
    for (int i = NX; i < NT; ++i) t->z[i] = 0; /* du^R, d delta */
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
  memcpy(c->XN, dx, sizeof dx);
  if (mtot == 0) mtot = 1;
  int it;
  for (it = 1; it <= max_iter; ++it) {
    double mu = 0, rpmax = 0;
    int off = 0;
    for (int k = 0; k < N; ++k) {
      Stage *t = &c->st[k];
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
    newton_system(c, RC, 1);
    double gN[3];
    for (int i = 0; i < 3; ++i) {
      double v = c->qN[i];
      for (int j = 0; j < 3; ++j) v += c->QN[i * 3 + j] * c->XN[j];
      gN[i] = v;
    }
    if (riccati_factor(c)) return -it;
    riccati_solve(c, gN);
    recover_duals(c, RC);
    double aff = max_step(c);
    double mu_aff = 0;
    for (int k = 0; k < N; ++k) {
      Stage *t = &c->st[k];
      for (int r = 0; r < t->m; ++r) mu_aff += (t->s[r] + aff * t->ds[r]) * (t->lam[r] + aff * t->dl[r]);
    }
    mu_aff /= mtot;
    double sigma = mu > 0 ? pow(mu_aff / mu, 3) : 0;
    if (sigma > 1) sigma = 1;
    off = 0;
    for (int k = 0; k < N; ++k) {
      Stage *t = &c->st[k];
      for (int r = 0; r < t->m; ++r) RC[off + r] = t->s[r] * t->lam[r] + t->ds[r] * t->dl[r] - sigma * mu;
      off += t->m;
    }
    newton_system(c, RC, 0);
    riccati_solve(c, gN);
    recover_duals(c, RC);
    double a = max_step(c);
    a = a < 1.0 ? 0.995 * a : 1.0;
    double stepmax = 0;
    for (int k = 0; k < N; ++k) {
      Stage *t = &c->st[k];
      for (int i = 0; i < NT; ++i) { t->z[i] += a * t->dz[i]; if (fabs(a * t->dz[i]) > stepmax) stepmax = fabs(a * t->dz[i]); }
      for (int r = 0; r < t->m; ++r) { t->s[r] += a * t->ds[r]; t->lam[r] += a * t->dl[r]; }
    }
    for (int i = 0; i < 3; ++i) c->XN[i] += a * c->DXN[i];
    if (mu < tol && rpmax < tol && stepmax < 1e3 * tol) break;
    if (it == max_iter) return -it;
  }
  return it;
}

static double wrap(double a) { return a - 2.0 * M_PI * floor((a + M_PI) / (2.0 * M_PI)); }

/* The stage function at (x_k, u_k) with the parameters in c->pk. */
static int eval_stage(RtiContext *c, const double *x, const double *u, StageOut *o) {
  const casadi_real *arg[3] = {x, u, c->pk};
  casadi_real *res[STAGE_N_OUT] = STAGE_RES(o);
  return STAGE_FUN(arg, res, c->iw, c->wk, 0);
}

/* The stage function at (x, u) with stage parameters p (npc + 3), into o (tests, diagnostics). */
int rti_eval_stage(RtiContext *c, const double *x, const double *u, const double *p, StageOut *o) {
  memcpy(c->pk, p, sizeof(double) * (c->npc + 3));
  return eval_stage(c, x, u, o);
}

static int fail(RtiInfo *info, int sqp_run, int qp_total, double step, int status) {
  info->sqp_iterations = sqp_run; info->qp_iterations = qp_total; info->status = status;
  info->violation = INFINITY; info->step = step;
  return status;
}

/* One or more GN-SQP iterations. w: stage-wise [x0 u0 ... xN] (in/out). pc: common stage
 * parameters (theta, goal, lam, obstacles, active) of length c->npc; xref: 3 (N+1).
 * active_rows: NIN mask (1 = live inequality). Returns info->status (RTI_OK, ...). */
int rti_iterate(RtiContext *c, const double *pc, const double *xref, const double *x0,
                const RtiWeights *wt, const int *active_rows, double *w, int sqp_iters,
                int qp_max_iter, double qp_tol, double step_tol, RtiInfo *info) {
  const int N = c->N;
  double *pk = c->pk;
  memcpy(pk, pc, sizeof(double) * c->npc);
  const double *qw = wt->q, *pw = wt->p, *rw = wt->r, *hw = wt->rh;
  double ws = wt->w_slack, vmax = wt->v_max, wmax = wt->omega_max, reg = wt->prox, regu = wt->prox_u;
  int qp_total = 0, sqp_run = 0, status = RTI_OK;
  double step = 0;
  memcpy(w, x0, NX * sizeof(double));
  for (int sq = 0; sq < sqp_iters; ++sq) {
    for (int k = 0; k < N; ++k) {
      memcpy(pk + c->npc, xref + NX * k, NX * sizeof(double));
      if (eval_stage(c, w + k * NZ, w + k * NZ + NX, &c->out[k])) return fail(info, sqp_run, qp_total, step, RTI_STAGE_EVAL_FAILED);
    }
    for (int k = 0; k < N; ++k) {
      Stage *t = &c->st[k];
      const StageOut *o = &c->out[k];
      const double *fv = o->f, *Jf = o->df_dz, *ph = o->phi, *Jp = o->dphi_dz, *gi = o->ineq, *Jg = o->dineq_dz, *e = o->e;
      const double *zk = w + k * NZ, *xk1 = w + (k + 1) * NZ;
      /* dphi/du^H, column-major J(i, j) = J[j * PHI_ROWS + i] */
      double a11 = Jp[Z_UH * PHI_ROWS + 0], a12 = Jp[(Z_UH + 1) * PHI_ROWS + 0];
      double a21 = Jp[Z_UH * PHI_ROWS + 1], a22 = Jp[(Z_UH + 1) * PHI_ROWS + 1];
      double det = a11 * a22 - a12 * a21;
      if (fabs(det) < 1e-12) return fail(info, sqp_run, qp_total, step, RTI_SINGULAR_DPHI_DUH);
      double inv[4] = {a22 / det, -a12 / det, -a21 / det, a11 / det};
      /* the z_k entries kept in zt, in zt order */
      static const int other[NT] = {Z_X, Z_X + 1, Z_X + 2, Z_UR, Z_UR + 1, Z_DELTA};
      memset(t->S, 0, sizeof t->S);
      memset(t->s0, 0, sizeof t->s0);
      for (int j = 0; j < NT; ++j) t->S[other[j] * NT + j] = 1.0;
      for (int j = 0; j < NT; ++j) {
        double c0 = Jp[other[j] * PHI_ROWS + 0], c1 = Jp[other[j] * PHI_ROWS + 1];
        t->S[Z_UH * NT + j] = -(inv[0] * c0 + inv[1] * c1);
        t->S[(Z_UH + 1) * NT + j] = -(inv[2] * c0 + inv[3] * c1);
      }
      t->s0[Z_UH] = -(inv[0] * ph[0] + inv[1] * ph[1]);
      t->s0[Z_UH + 1] = -(inv[2] * ph[0] + inv[3] * ph[1]);
      /* Gauss-Newton Hessian diagonal of the cost (13) in z order (x, u^R, u^H, delta); its gradient
       * at z_k is cf * zv (e_k for the states) */
      double Hd[NZ] = {2 * qw[0] + reg, 2 * qw[1] + reg, 2 * qw[2] + reg, 2 * rw[0] + regu, 2 * rw[1] + regu, 2 * hw[0] + regu, 2 * hw[1] + regu, 2 * ws};
      double cf[NZ] = {2 * qw[0], 2 * qw[1], 2 * qw[2], 2 * rw[0], 2 * rw[1], 2 * hw[0], 2 * hw[1], 2 * ws};
      double zv[NZ] = {e[0], e[1], e[2], zk[Z_UR], zk[Z_UR + 1], zk[Z_UH], zk[Z_UH + 1], zk[Z_DELTA]};
      for (int i = 0; i < NT; ++i)
        for (int j = 0; j < NT; ++j) {
          double v = 0;
          for (int l = 0; l < NZ; ++l) v += t->S[l * NT + i] * Hd[l] * t->S[l * NT + j];
          t->Q[i * NT + j] = v;
        }
      /* q = S^T (Hd s0 + cf zv). The sum of two products is contracted explicitly, one way: with
       * -ffp-contract=fast gcc would pick which product to fuse from the shape of the code around it */
      for (int i = 0; i < NT; ++i) {
        double v = 0;
        for (int l = 0; l < NZ; ++l) v += t->S[l * NT + i] * fma(cf[l], zv[l], Hd[l] * t->s0[l]);
        t->q[i] = v;
      }
      /* dynamics: dx+ = Jf (S zt + s0) + f - x_{k+1} */
      for (int i = 0; i < NX; ++i) {
        double bv = fv[i] - xk1[i];
        for (int l = 0; l < NZ; ++l) bv += Jf[l * F_ROWS + i] * t->s0[l];
        t->b[i] = bv;
        for (int j = 0; j < NT; ++j) {
          double v = 0;
          for (int l = 0; l < NZ; ++l) v += Jf[l * F_ROWS + i] * t->S[l * NT + j];
          if (j < NX) t->A[i * NX + j] = v; else t->B[i * NX + j - NX] = v;
        }
      }
      int m = 0;
      for (int r = 0; r < NIN; ++r) {
        if (!active_rows[r]) continue;
        double dv = -gi[r];
        for (int l = 0; l < NZ; ++l) dv -= Jg[l * INEQ_ROWS + r] * t->s0[l];
        for (int j = 0; j < NT; ++j) {
          double v = 0;
          for (int l = 0; l < NZ; ++l) v += Jg[l * INEQ_ROWS + r] * t->S[l * NT + j];
          t->C[m * NT + j] = v;
        }
        t->d[m] = dv;
        ++m;
      }
      /* |u^R| box (du^R is zt[NX..NX+1]): du_R >= -vmax - u_R, -du_R >= u_R - vmax */
      double lim[2] = {vmax, wmax};
      for (int i = 0; i < 2; ++i) {
        memset(&t->C[m * NT], 0, NT * sizeof(double));
        t->C[m * NT + NX + i] = 1.0; t->d[m] = -lim[i] - zk[Z_UR + i]; ++m;
        memset(&t->C[m * NT], 0, NT * sizeof(double));
        t->C[m * NT + NX + i] = -1.0; t->d[m] = zk[Z_UR + i] - lim[i]; ++m;
      }
      t->m = m;
    }
    /* terminal */
    const double *xN = w + N * NZ;
    const double *rN = xref + NX * N;
    double eN[3] = {xN[0] - rN[0], xN[1] - rN[1], wrap(xN[2] - rN[2])};
    memset(c->QN, 0, sizeof c->QN);
    for (int i = 0; i < NX; ++i) { c->QN[i * 4] = 2 * pw[i] + reg; c->qN[i] = 2 * pw[i] * eN[i]; }
    ++sqp_run;
    int its = qp_ip(c, qp_max_iter, qp_tol);
    if (its < 0) { qp_total += -its; status = RTI_QP_FAILED; break; }
    qp_total += its;
    step = 0;
    for (int k = 0; k < N; ++k) {
      Stage *t = &c->st[k];
      double *zk = w + k * NZ;
      for (int l = 0; l < NZ; ++l) {
        double v = t->s0[l];
        for (int j = 0; j < NT; ++j) v += t->S[l * NT + j] * t->z[j];
        if (l < NX && k == 0) v = 0.0;
        zk[l] += v;
        if (fabs(v) > step) step = fabs(v);
      }
    }
    for (int i = 0; i < NX; ++i) { w[N * NZ + i] += c->XN[i]; if (fabs(c->XN[i]) > step) step = fabs(c->XN[i]); }
    if (step < step_tol) break;
  }
  /* constraint violation at the new iterate */
  double viol = 0;
  for (int k = 0; k < N; ++k) {
    memcpy(pk + c->npc, xref + NX * k, NX * sizeof(double));
    StageOut *o = &c->out[k];
    if (eval_stage(c, w + k * NZ, w + k * NZ + NX, o)) return fail(info, sqp_run, qp_total, step, RTI_STAGE_EVAL_FAILED);
    for (int i = 0; i < NX; ++i) { double v = fabs(o->f[i] - w[(k + 1) * NZ + i]); if (v > viol) viol = v; }
    for (int i = 0; i < PHI_ROWS; ++i) { double v = fabs(o->phi[i]); if (v > viol) viol = v; }
    for (int r = 0; r < NIN; ++r) if (active_rows[r] && -o->ineq[r] > viol) viol = -o->ineq[r];
    const double *zk = w + k * NZ;
    if (fabs(zk[Z_UR]) - vmax > viol) viol = fabs(zk[Z_UR]) - vmax;
    if (fabs(zk[Z_UR + 1]) - wmax > viol) viol = fabs(zk[Z_UR + 1]) - wmax;
  }
  info->sqp_iterations = sqp_run; info->qp_iterations = qp_total; info->status = status;
  info->violation = viol; info->step = step;
  return status;
}
