/*
 * fm_runtime.c -- the generic, FMI-version independent fingersim FMU runtime.
 *
 * Implements fm_runtime.h on top of one model table (FM_MODEL, fm_model.h):
 * instances and their memory, logging and the state-machine check, setting
 * and getting values by value reference, evaluation of the model (Newton
 * solve of the implicit unknowns z with a parameter homotopy as fallback,
 * then assertions, ode and outputs), initialization, the two co-simulation
 * integrators (explicit Dormand-Prince 5(4), the L-stable Rosenbrock
 * method RODAS3 and the extrapolated linearly implicit Euler method for stiff
 * models), the sample instants of discrete-time states,
 * directional and adjoint derivatives and FMU states (copy, restore,
 * serialization).
 *
 * Hand-written once for all models; nothing here is model specific.
 */
#if defined(__MINGW32__) && !defined(__USE_MINGW_ANSI_STDIO)
#define __USE_MINGW_ANSI_STDIO 1   /* C99 printf formats (%zu, %lld) on Windows */
#endif
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fm_runtime.h"

#define FM_MAX_STEPS   100000   /* internal integrator steps per communication step */
#define FM_MAX_HOMOTOPY    64   /* largest number of parameter-homotopy substeps */
#define FM_NSTAGE           7   /* Dormand-Prince stages */
#define FM_ROS_NSTAGE       4   /* RODAS3 stages */
#define FM_EX_COLS          8   /* columns of the linearly implicit Euler extrapolation */
#define FM_XP_P             4   /* phi functions phi_1 .. phi_4 of the exponential method */
#define FM_XP_LEVELS       30   /* squarings of its matrix exponential at most (|h J|_1 <= 2^29) */
#define FM_STATE_VERSION    3   /* format version of serialized FMU states */
/* Inputs (and state values set with fmiSetReal/fmiSetFloat64) may exceed a
 * bound by FM_BOUND_TOL * max(1, |bound|) silently; beyond that the value is
 * used and a warning is logged once per variable. Parameters and solver
 * settings outside their bounds are errors. */
#define FM_BOUND_TOL     1e-6
/* Work of one fmiDoStep is bounded: at most FM_MAX_SAMPLES sample instants
 * (discrete-time states) and FM_MAX_STEPS internal integrator steps; a longer
 * step is refused with an error (samples, before anything is computed) or
 * discarded (integrator steps). */
#define FM_MAX_SAMPLES   1000000
/* cs_rtol and the importer's tolerance must lie in [FM_RTOL_MIN, FM_RTOL_MAX]:
 * below, the integrator needs steps under the rounding of t; above, the
 * error control no longer keeps the explicit method stable. */
#define FM_RTOL_MIN      1e-14
#define FM_RTOL_MAX      1e-2

struct fm_instance {
    const fm_model *m;
    int fmi;                    /* 2 or 3 */
    fm_type type;
    int state;                  /* one FM_S_* bit */
    char *name;
    fm_callbacks cb;
    int logging_on;             /* debug logging (logCalls) switched on */
    unsigned log_mask;          /* enabled FM_LOG_* categories */

    /* numeric state: this, and only this, goes into an FMU state */
    double t;
    double *x, *u, *p, *z, *xdot, *y, *s;
    double *xd;                 /* nd discrete-time states */
    double t_start;             /* experiment start time: sample instants t_start + k * sample_period */
    long long k_sample;         /* index k of the next sample instant not yet performed */
    double h_next;              /* integrator step proposed for the next step, 0: none */
    double last_ok_time;        /* end of the last successful communication step */
    int stop_defined;           /* the importer gave a stop time ... */
    double t_stop;              /* ... this one: fmiDoStep beyond it is an error */
    int dirty;                  /* something changed since the last evaluation */
    int solver_set[FM_SOLVER_COUNT];  /* solver setting set explicitly by the importer */
    int last_step_status;
    int event_mode_used;        /* FMI 3 co-simulation: importer uses event mode */

    /* lookup: the variable of each vector element (NULL: not in the table) */
    const fm_variable **vx, **vdx, **vu, **vp, **vy, **vxd;
    double *p_default;          /* parameter start values (homotopy origin) */

    /* the last point where z solved the implicit equations on the model's
     * branch (continuation starts there); anc_valid 0: none yet */
    int anc_valid;
    double anc_t, *anc_x, *anc_p, *anc_z;
    double *x_default;          /* state start values (origin of the default homotopy) */

    /* scratch vectors */
    double *zs, *ztry, *zc, *pk, *r, *a, *xk, *bv;
    double *x0, *z0, *xdot0, *y0, *k[FM_NSTAGE], *xs, *x5;
    double *xd0, *xdn;          /* discrete states at the step start, after an update */
    double *jac, *lu;           /* nx * nx, column major: d xdot / d x and the LU factors */
    double *ros_u[FM_ROS_NSTAGE], *ros_ft, *ros_f, *ros_y, *ros_rhs;
    double *ex_row[2][FM_EX_COLS], *ex_y, *ex_d, *ex_f;   /* extrapolation tableau rows, substeps */
    int *piv;                   /* nx row interchanges of the LU factorization */
    /* exponential Rosenbrock method, n1 = nx + 1 (t appended for models whose der(x) uses t):
     * h J~ and a Horner term, phi_k(h J~ / 2^s) (k = 1..FM_XP_P), exp(h J~ / 2^(s-k)) (k = 0..s),
     * the n1 x FM_XP_P blocks of the augmented exponential, its right-hand sides, and vectors */
    double *xp_a, *xp_t, *xp_phi[FM_XP_P + 1], *xp_e[FM_XP_LEVELS + 1], *xp_x, *xp_y, *xp_b;
    double *xp_f, *xp_w, *xp_d2, *xp_d3, *xp_u, *xp_d;
    int xp_s;                   /* squarings s of the current h J~ */
    /* models with a constant Jacobian (fm_model.jac_const): phi_1(h J) (nx x nx) for the
     * step xp_h and the parameters xp_p it was computed with; xp_cached 0: none */
    double *xp_phi1, *xp_p, xp_h;
    int xp_cached;
    long n_accepted, n_rejected, n_jac;   /* statistics of the current fm_do_step */
    double *dx, *du, *dp, *dxdot, *dy, *bx, *bu, *bp;

    /* kernel work arrays, shared by all kernels (called one at a time) */
    const double **arg;
    double **res;
    long long *iw;
    double *w;
    double *block;              /* all double vectors above live in here */

    unsigned char *warned;      /* nvars: a bound violation of this variable was reported */
    int *bounded, nbounded;     /* indices of the calculated variables with a bound (check_bounds) */
    double **value;             /* nvars: where the value of vars[i] is held (var_ptr, once) */
    int vr_direct;              /* 1: vars[i].vr == i for every i (value references numbered as
                                   generated): value reference r is held at *value[r] */
    struct fm_fmu_state *states;  /* FMU states of this instance not yet freed (a list) */

    char msg[768];              /* reason of the last evaluation failure */
};

typedef struct fm_fmu_state {   /* an FMU state: a copy of the numeric state */
    char magic[8];
    const fm_model *model;
    int fmi, type;
    struct fm_fmu_state *next, *prev;   /* the instance's list of outstanding states */
    size_t n;
    double v[];
} fm_fmu_state;

typedef struct {                /* header of a serialized FMU state */
    char magic[8];
    uint32_t version, fmi, type, nx, nu, np, nz, ny, ns, nxd, ndoubles, name_len, token_len;
    uint32_t checksum[2];       /* FNV-1a 64 of name, token and payload (low, high word) */
} fm_serial_header;

const char *const fm_log_category_names[FM_LOG_NCATEGORIES] = {
    "logCalls", "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal"
};

/* ======================================================================== */
/* memory, logging, state machine                                           */
/* ======================================================================== */

static void *fm_alloc(const fm_callbacks *cb, size_t n, size_t size) {
    if (n == 0) n = 1;
    return cb->alloc ? cb->alloc(n, size) : calloc(n, size);
}

static void fm_dealloc(const fm_callbacks *cb, void *ptr) {
    if (!ptr) return;
    if (cb->free) cb->free(ptr); else free(ptr);
}

static unsigned status_category(fm_status st) {
    switch (st) {
    case FM_WARNING: return FM_LOG_WARNING;
    case FM_DISCARD: return FM_LOG_DISCARD;
    case FM_ERROR:   return FM_LOG_ERROR;
    case FM_FATAL:   return FM_LOG_FATAL;
    default:         return FM_LOG_CALLS;
    }
}

static const char *category_name(unsigned cat) {
    int i;
    for (i = 0; i < FM_LOG_NCATEGORIES; i++)
        if (cat == (1u << i)) return fm_log_category_names[i];
    return "logCalls";
}

/* FMI 3: with loggingOn = false the FMU does not call logMessage at all
 * (FMI 3.0, fmi3Instantiate*, until fmi3SetDebugLogging switches it on).
 * FMI 2: loggingOn switches debug logging only: a Warning, Discard or Error
 * status is reported through the logger whatever loggingOn is (FMI 2.0.4,
 * section 2.1.3: the logger "was called" and shows the message only in
 * debug mode), unless its category was switched off; the call trace only
 * while debug logging is on. */
static int log_enabled(const fm_instance *I, unsigned cat) {
    if (!I || !I->cb.bridge) return 0;
    if (I->fmi == 3 && !I->logging_on) return 0;
    if (cat == FM_LOG_CALLS) return I->logging_on && (I->log_mask & cat);
    return (I->log_mask & cat) != 0;
}

static void vlog(const fm_instance *I, fm_status st, unsigned cat, const char *fmt, va_list ap) {
    char buf[1024];
    if (!log_enabled(I, cat)) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    I->cb.bridge(I->cb.logger, I->cb.env, I->name ? I->name : "", st, category_name(cat), buf);
}

void fm_log(fm_instance *I, fm_status st, const char *fmt, ...) {
    va_list ap;
    if (I && st >= FM_ERROR) I->state = I->fmi == 2 ? FM_S_ERROR : FM_S_TERMINATED;
    va_start(ap, fmt);
    vlog(I, st, status_category(st), fmt, ap);
    va_end(ap);
}

void fm_log_call(fm_instance *I, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog(I, FM_OK, FM_LOG_CALLS, fmt, ap);
    va_end(ap);
}

int fm_logging_calls(const fm_instance *I) { return log_enabled(I, FM_LOG_CALLS); }

/* Logging before an instance exists (fm_instantiate failures). */
static void log_early(const fm_callbacks *cb, const char *name, const char *fmt, ...) FM_FORMAT(3, 4);
static void log_early(const fm_callbacks *cb, const char *name, const char *fmt, ...) {
    char buf[1024];
    va_list ap;
    if (!cb || !cb->bridge) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    cb->bridge(cb->logger, cb->env, name ? name : "", FM_ERROR, "logStatusError", buf);
}

static const char *state_name(const fm_instance *I, int st) {
    static const char *const n2[FM_S_COUNT] = {
        "instantiated", "initializationMode", "eventMode", "continuousTimeMode",
        "stepComplete", "stepFailed", "terminated", "error" };
    static const char *const n3[FM_S_COUNT] = {
        "instantiated", "initializationMode", "eventMode", "continuousTimeMode",
        "stepMode", "stepDiscarded", "terminated", "error" };
    int i;
    for (i = 0; i < FM_S_COUNT; i++)
        if (st == (1 << i)) return I->fmi == 2 ? n2[i] : n3[i];
    return "unknown";
}

int fm_state(const fm_instance *I) { return I->state; }
void fm_set_machine_state(fm_instance *I, int state) { I->state = state; }
fm_type fm_instance_type(const fm_instance *I) { return I->type; }
const fm_model *fm_instance_model(const fm_instance *I) { return I->m; }
double fm_time(const fm_instance *I) { return I->t; }
double fm_last_successful_time(const fm_instance *I) { return I->last_ok_time; }
fm_status fm_last_step_status(const fm_instance *I) { return (fm_status)I->last_step_status; }
void fm_set_event_mode_used(fm_instance *I, int used) { I->event_mode_used = used; }
int fm_event_mode_used(const fm_instance *I) { return I->event_mode_used; }

int fm_check(fm_instance *I, const char *func, int mask) {
    char allowed[256];
    size_t len = 0;
    int i;
    if ((mask & FM_ONLY_ME) && I->type != FM_MODEL_EXCHANGE) {
        fm_log(I, FM_ERROR, "%s: only for Model Exchange, this is a Co-Simulation instance", func);
        return 0;
    }
    if ((mask & FM_ONLY_CS) && I->type != FM_CO_SIMULATION) {
        fm_log(I, FM_ERROR, "%s: only for Co-Simulation, this is a Model Exchange instance", func);
        return 0;
    }
    if (I->state & mask) return 1;
    allowed[0] = '\0';
    for (i = 0; i < FM_S_COUNT; i++) {
        if (!(mask & (1 << i))) continue;
        if (I->fmi == 3 && ((1 << i) & (FM_S_STEP_FAILED | FM_S_ERROR))) continue;
        len += (size_t)snprintf(allowed + len, sizeof allowed - len, "%s%s",
                                len ? ", " : "", state_name(I, 1 << i));
        if (len >= sizeof allowed) break;
    }
    fm_log(I, FM_ERROR, "%s: called in state %s, allowed in %s", func, state_name(I, I->state),
           len ? allowed : "no state of this FMU");
    return 0;
}

int fm_null(fm_instance *I, const char *func, const char *what, const void *ptr, size_t n) {
    if (ptr || n == 0) return 0;
    fm_log(I, FM_ERROR, "%s: %s is NULL", func, what);
    return 1;
}

fm_status fm_set_debug_logging(fm_instance *I, const char *func, int on, size_t n,
                               const char *const categories[]) {
    unsigned mask = 0;
    size_t i;
    int j;
    if (n == 0) {
        I->logging_on = on;
        I->log_mask = FM_LOG_ALL;
        return FM_OK;
    }
    if (fm_null(I, func, "categories[]", categories, n)) return FM_ERROR;
    for (i = 0; i < n; i++) {
        unsigned bit = 0;
        if (categories[i] && strcmp(categories[i], "logAll") == 0) bit = FM_LOG_ALL;
        for (j = 0; j < FM_LOG_NCATEGORIES && categories[i]; j++)
            if (strcmp(categories[i], fm_log_category_names[j]) == 0) bit = 1u << j;
        if (!bit) {
            fm_log(I, FM_ERROR, "%s: unknown log category '%s' (known: logAll, logCalls, "
                   "logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal)",
                   func, categories[i] ? categories[i] : "(null)");
            return FM_ERROR;
        }
        mask |= bit;
    }
    if (on) { I->logging_on = 1; I->log_mask = mask; }
    else I->log_mask &= ~mask;
    return FM_OK;
}

/* ======================================================================== */
/* variables                                                                */
/* ======================================================================== */

static const fm_variable *find_var_sorted(const fm_model *m, unsigned int vr) {
    int lo = 0, hi = m->nvars - 1;
    while (lo <= hi) {
        int mid = (lo + hi) / 2;
        if (m->vars[mid].vr == vr) return &m->vars[mid];
        if (m->vars[mid].vr < vr) lo = mid + 1; else hi = mid - 1;
    }
    return NULL;
}

/* The variable of value reference vr, or NULL. The generator numbers the
 * variables 0, 1, 2, ...: then vars[vr] is the one (O(1)); any other
 * numbering is found by bisection (vars is sorted by value reference). */
static inline const fm_variable *find_var(const fm_model *m, unsigned int vr) {
    if (vr < (unsigned int)m->nvars && m->vars[vr].vr == vr) return &m->vars[vr];
    return find_var_sorted(m, vr);
}

static const fm_variable *lookup(fm_instance *I, const char *func, unsigned int vr) {
    const fm_variable *v = find_var(I->m, vr);
    if (!v)
        fm_log(I, FM_ERROR, "%s: value reference %u is not a variable of this model (valid %u..%u)",
               func, vr, I->m->vars[0].vr, I->m->vars[I->m->nvars - 1].vr);
    return v;
}

static double *var_ptr(fm_instance *I, const fm_variable *v) {
    switch (v->kind) {
    case FM_TIME:       return &I->t;
    case FM_STATE:      return &I->x[v->index];
    case FM_DERIVATIVE: return &I->xdot[v->index];
    case FM_INPUT:      return &I->u[v->index];
    case FM_PARAMETER:  return &I->p[v->index];
    case FM_OUTPUT:     return &I->y[v->index];
    case FM_SOLVER:     return &I->s[v->index];
    case FM_DISCRETE:   return &I->xd[v->index];
    }
    return NULL;
}

static const char *xname(const fm_instance *I, int i, char *buf, size_t len) {
    if (I->vx[i]) return I->vx[i]->name;
    snprintf(buf, len, "x[%d]", i);
    return buf;
}

/* ======================================================================== */
/* evaluation                                                               */
/* ======================================================================== */

static int call(fm_instance *I, const fm_kernel *k, const double *const *args, int nargs,
                double *const *res, int nres) {
    int i;
    for (i = 0; i < nargs; i++) I->arg[i] = args[i];
    for (i = 0; i < nres; i++) I->res[i] = res[i];
    return k->eval(I->arg, I->res, I->iw, I->w, 0);
}

/* The common arguments (t, x, u, p, z, xd) of every kernel; u and xd are the
 * instance's. */
static void base_args(const fm_instance *I, const double **args, const double *t, const double *x,
                      const double *p, const double *z) {
    args[0] = t; args[1] = x; args[2] = I->u; args[3] = p; args[4] = z; args[5] = I->xd;
}

static int all_finite(const double *v, int n) {
    int i;
    double acc = 0;   /* v * 0 is +-0 for finite v and NaN for infinite or NaN v: no branch per element */
    for (i = 0; i < n; i++) acc += v[i] * 0.0;
    return acc == 0;
}

/* One call of the Newton kernel: zout from zguess at parameters p. */
static int newton(fm_instance *I, double t, const double *x, const double *p,
                  const double *zguess, double *zout) {
    const double *args[6];
    base_args(I, args, &t, x, p, zguess);
    if (call(I, &I->m->solve, args, 6, &zout, 1)) return 0;
    return all_finite(zout, I->m->nz);
}

/* The closed-form solution (fm_model.closed) at (t, x, p), the guess passed
 * for the choice between roots; 0 if the model has none or it is not finite
 * (e.g. a negative square-root argument: the caller falls back to Newton). */
static int closed_form(fm_instance *I, double t, const double *x, const double *p,
                       const double *zguess, double *zout) {
    const double *args[6];
    if (!I->m->closed.eval) return 0;
    base_args(I, args, &t, x, p, zguess);
    if (call(I, &I->m->closed, args, 6, &zout, 1)) return 0;
    return all_finite(zout, I->m->nz);
}

/* Is z a solution at (t, x, p)? Reports the worst residual (relative to its
 * tolerance) in *worst / *worst_r. */
static int converged(fm_instance *I, double t, const double *x, const double *p, const double *z,
                     int *worst, double *worst_r) {
    const fm_model *m = I->m;
    const double *args[6];
    double ratio_max = -1;
    int k, ok = 1;
    base_args(I, args, &t, x, p, z);
    if (call(I, &m->resid, args, 6, &I->r, 1))
        for (k = 0; k < m->nz; k++) I->r[k] = NAN;
    for (k = 0; k < m->nz; k++) {
        double tol = m->resid_tol * (1 + fabs(m->z_nominal ? m->z_nominal[k] : 1.0));
        double ratio = fabs(I->r[k]) / tol;
        if (!isfinite(z[k]) || !isfinite(I->r[k])) ratio = INFINITY;
        if (!(ratio <= 1)) ok = 0;
        if (ratio > ratio_max) { ratio_max = ratio; *worst = k; *worst_r = I->r[k]; }
    }
    return ok;
}

/* Are the branch indicators of the solution z at (t, x, p) of the model's
 * signs (the branch of the documented assembly, fm_model.branch_sign)? */
static int on_branch(fm_instance *I, double t, const double *x, const double *p, const double *z, int *which) {
    const fm_model *m = I->m;
    const double *args[6];
    int i;
    if (m->nb == 0 || !m->branch.eval) return 1;
    base_args(I, args, &t, x, p, z);
    if (call(I, &m->branch, args, 6, &I->bv, 1)) { *which = 0; return 0; }
    for (i = 0; i < m->nb; i++) {
        if (!(I->bv[i] * m->branch_sign[i] > 0)) { *which = i; return 0; }
    }
    return 1;
}

/* Continue the solution from z0 at (t0, x0, p0) to (t1, x1, p1) in n equal
 * substeps (t, x and p linear in between), Newton at each from the previous
 * solution, each converged and on the model's branch. On success zout holds
 * the solution at the end and 0 is returned; otherwise 1, with *off_branch
 * set if a substep converged on another branch (indicator *which). */
static int continuation(fm_instance *I, double t0, const double *x0, const double *p0, const double *z0,
                        double t1, const double *x1, const double *p1, int n, double *zout,
                        int *off_branch, int *which) {
    const fm_model *m = I->m;
    int k, i, dk;
    double dr;
    memcpy(I->zc, z0, (size_t)m->nz * sizeof(double));
    for (k = 1; k <= n; k++) {
        double lambda = (double)k / n, tk = k == n ? t1 : t0 + lambda * (t1 - t0);
        const double *xk = x1, *pk = p1;
        if (k < n) {
            for (i = 0; i < m->nx; i++) I->xk[i] = x0[i] + lambda * (x1[i] - x0[i]);
            for (i = 0; i < m->np; i++) I->pk[i] = p0[i] + lambda * (p1[i] - p0[i]);
            xk = I->xk;
            pk = I->pk;
        }
        if (!newton(I, tk, xk, pk, I->zc, I->ztry) || !converged(I, tk, xk, pk, I->ztry, &dk, &dr)) return 1;
        if (!on_branch(I, tk, xk, pk, I->ztry, which)) { *off_branch = 1; return 1; }
        memcpy(I->zc, I->ztry, (size_t)m->nz * sizeof(double));
    }
    memcpy(zout, I->zc, (size_t)m->nz * sizeof(double));
    return 0;
}

/* Solve 0 = resid(t, x, u, p, z) for z on the model's solution branch,
 * warm-started from z; on success z is overwritten with the solution, else z
 * is unchanged and I->msg says why. In order:
 *  0. the closed-form solution, if the model has one (fm_model.closed), kept
 *     when it passes the same checks as a Newton result (residuals within
 *     tolerance, on the branch);
 *  1. Newton from z (the last solution: the usual case of a small step);
 *  2. continuation from the last solution on the branch (the anchor) in
 *     2, 4, ..., FM_MAX_HOMOTOPY substeps, when 1 failed or converged on
 *     another branch (a long step or a large change of the states);
 *  3. homotopy from the model's documented start (default parameters, the
 *     states' start values, the model's guess) in 1, 2, ..., FM_MAX_HOMOTOPY
 *     substeps (initialization, or when no anchor is left). */
static int solve_z(fm_instance *I, double t, const double *x, double *z) {
    const fm_model *m = I->m;
    int nz = m->nz, worst = 0, n, off_branch = 0, which = 0, ok;
    double worst_r = 0;

    if (nz == 0) return 0;

    if (closed_form(I, t, x, I->p, z, I->ztry) && converged(I, t, x, I->p, I->ztry, &worst, &worst_r) &&
        on_branch(I, t, x, I->p, I->ztry, &which)) {
        memcpy(z, I->ztry, (size_t)nz * sizeof(double));
        return 0;
    }
    ok = newton(I, t, x, I->p, z, I->ztry);
    if (converged(I, t, x, I->p, I->ztry, &worst, &worst_r) && ok) {
        if (on_branch(I, t, x, I->p, I->ztry, &which)) {
            memcpy(z, I->ztry, (size_t)nz * sizeof(double));
            return 0;
        }
        off_branch = 1;
    }
    if (I->anc_valid) {
        for (n = 2; n <= FM_MAX_HOMOTOPY; n *= 2)
            if (!continuation(I, I->anc_t, I->anc_x, I->anc_p, I->anc_z, t, x, I->p, n, z, &off_branch, &which))
                return 0;
    }
    for (n = 1; n <= FM_MAX_HOMOTOPY; n *= 2)
        if (!continuation(I, t, I->x_default, I->p_default, m->z_guess, t, x, I->p, n, z, &off_branch, &which))
            return 0;

    if (off_branch)
        snprintf(I->msg, sizeof I->msg,
                 "the implicit equations at t = %g have a solution only on another branch (%s changed "
                 "sign; continuation in up to %d substeps did not stay on the model's branch)", t,
                 m->branch_names ? m->branch_names[which] : "?", FM_MAX_HOMOTOPY);
    else
        snprintf(I->msg, sizeof I->msg,
                 "could not solve the implicit equations at t = %g: residual '%s' = %.1e after Newton "
                 "(tolerance %.1e)", t, m->resid_names ? m->resid_names[worst] : "?", worst_r,
                 m->resid_tol * (1 + fabs(m->z_nominal ? m->z_nominal[worst] : 1.0)));
    return 1;
}

/* I->z solves the implicit equations at (I->t, I->x, I->p): remember it as
 * the anchor of later continuations. */
static void set_anchor(fm_instance *I) {
    const fm_model *m = I->m;
    if (m->nz == 0) return;
    I->anc_valid = 1;
    I->anc_t = I->t;
    memcpy(I->anc_x, I->x, (size_t)m->nx * sizeof(double));
    memcpy(I->anc_p, I->p, (size_t)m->np * sizeof(double));
    memcpy(I->anc_z, I->z, (size_t)m->nz * sizeof(double));
}

/* 0 if all assertions hold at (t, x, z), else 1 with I->msg set. */
static int check_asserts(fm_instance *I, double t, const double *x, const double *z) {
    const fm_model *m = I->m;
    const double *args[6];
    int k;
    if (m->na == 0 || !m->asserts.eval) return 0;
    base_args(I, args, &t, x, I->p, z);
    if (call(I, &m->asserts, args, 6, &I->a, 1)) {
        snprintf(I->msg, sizeof I->msg, "the assertions could not be evaluated at t = %g", t);
        return 1;
    }
    for (k = 0; k < m->na; k++) {
        if (!(I->a[k] > 0)) {
            snprintf(I->msg, sizeof I->msg, "assertion failed at t = %g: %s", t,
                     m->assert_messages ? m->assert_messages[k] : "?");
            return 1;
        }
    }
    return 0;
}

/* Evaluate the model at (t, x): solve z (warm start from and result into z),
 * check the assertions, compute xdot and, if y != NULL, the outputs.
 * Returns 0 on success, else 1 with I->msg set (z unchanged then). */
static int evaluate_at(fm_instance *I, double t, const double *x, double *z, double *xdot, double *y,
                       int stage) {
    const fm_model *m = I->m;
    const double *args[6];
    char buf[32];
    int i;

    if (stage && !m->ode_uses_z && !y) {
        /* an integrator stage of a model whose derivatives do not use z: no
         * Newton solve here; z is solved at the end of the step */
    } else if (solve_z(I, t, x, z)) {
        char newton_msg[sizeof I->msg];
        memcpy(newton_msg, I->msg, sizeof newton_msg);
        /* a violated assertion (e.g. a non-positive length) explains more */
        if (!check_asserts(I, t, x, z)) memcpy(I->msg, newton_msg, sizeof newton_msg);
        return 1;
    }
    if (!(stage && !m->ode_uses_z && !y) && check_asserts(I, t, x, z)) return 1;

    base_args(I, args, &t, x, I->p, z);
    if (m->nx > 0) {
        if (call(I, &m->ode, args, 6, &xdot, 1)) {
            snprintf(I->msg, sizeof I->msg, "the state derivatives could not be evaluated at t = %g", t);
            return 1;
        }
        for (i = 0; i < m->nx; i++) {
            if (!isfinite(xdot[i])) {
                snprintf(I->msg, sizeof I->msg, "%s = %g is not finite at t = %g",
                         I->vdx[i] ? I->vdx[i]->name : xname(I, i, buf, sizeof buf), xdot[i], t);
                return 1;
            }
        }
    }
    if (y && m->ny > 0) {
        if (call(I, &m->out, args, 6, &y, 1)) {
            snprintf(I->msg, sizeof I->msg, "the outputs could not be evaluated at t = %g", t);
            return 1;
        }
        if (!all_finite(y, m->ny)) {
            for (i = 0; i < m->ny && isfinite(y[i]); i++) continue;
            snprintf(I->msg, sizeof I->msg, "output %s = %g is not finite at t = %g",
                     I->vy[i] ? I->vy[i]->name : "?", y[i], t);
            return 1;
        }
    }
    return 0;
}

static int evaluate(fm_instance *I, double t, const double *x, double *z, double *xdot, double *y) {
    return evaluate_at(I, t, x, z, xdot, y, 0);
}

/* evaluate() for an integrator stage (xdot only). */
static int evaluate_stage(fm_instance *I, double t, const double *x, double *z, double *xdot) {
    return evaluate_at(I, t, x, z, xdot, NULL, 1);
}

/* Bring z, xdot, y up to date; no logging. */
static int update_quiet(fm_instance *I) {
    if (!I->dirty) return 0;
    if (evaluate(I, I->t, I->x, I->z, I->xdot, I->y)) return 1;
    I->dirty = 0;
    set_anchor(I);
    return 0;
}

/* Warn about calculated values outside their bounds: once per variable and
 * instance (until reset), ignoring excursions within rounding of the bound. */
static fm_status check_bounds(fm_instance *I, const char *func) {
    const fm_model *m = I->m;
    fm_status st = FM_OK;
    int j;
    for (j = 0; j < I->nbounded; j++) {
        int i = I->bounded[j];
        const fm_variable *v = &m->vars[i];
        double val;
        if (I->warned[i]) continue;
        val = *var_ptr(I, v);
        if (v->has_min && val < v->min - 1e-12 * (1.0 + fabs(v->min))) {
            fm_log(I, FM_WARNING, "%s: %s = %g is below its minimum %g at t = %g "
                   "(further violations of this bound are not reported)", func, v->name, val, v->min, I->t);
            I->warned[i] = 1;
            st = FM_WARNING;
        } else if (v->has_max && val > v->max + 1e-12 * (1.0 + fabs(v->max))) {
            fm_log(I, FM_WARNING, "%s: %s = %g is above its maximum %g at t = %g "
                   "(further violations of this bound are not reported)", func, v->name, val, v->max, I->t);
            I->warned[i] = 1;
            st = FM_WARNING;
        }
    }
    return st;
}

fm_status fm_refresh(fm_instance *I, const char *func) {
    if (!I->dirty) return FM_OK;
    if (update_quiet(I)) {
        /* in continuous-time mode the integrator may retry with a smaller step */
        fm_status st = (I->state & FM_S_CONT) ? FM_DISCARD : FM_ERROR;
        fm_log(I, st, "%s: %s", func, I->msg);
        return st;
    }
    return check_bounds(I, func);
}

/* ======================================================================== */
/* life cycle                                                               */
/* ======================================================================== */

static void set_start_values(fm_instance *I) {
    const fm_model *m = I->m;
    int i;
    I->t = m->default_start_time;
    memset(I->xdot, 0, (size_t)m->nx * sizeof(double));
    memset(I->y, 0, (size_t)m->ny * sizeof(double));
    memcpy(I->p, I->p_default, (size_t)m->np * sizeof(double));
    for (i = 0; i < m->nvars; i++) {
        if (m->vars[i].kind == FM_INPUT) I->u[m->vars[i].index] = m->vars[i].start;
        if (m->vars[i].kind == FM_STATE) I->x[m->vars[i].index] = I->x_default[m->vars[i].index] = m->vars[i].start;
        if (m->vars[i].kind == FM_DISCRETE) I->xd[m->vars[i].index] = m->vars[i].start;
    }
    I->t_start = I->t;
    I->k_sample = 0;
    for (i = 0; i < m->nz; i++) I->z[i] = m->z_guess ? m->z_guess[i] : 0.0;
    for (i = 0; i < FM_SOLVER_COUNT; i++) {
        I->s[i] = m->solver_start ? m->solver_start[i] : 1e-6;
        I->solver_set[i] = 0;
    }
    I->h_next = 0;
    I->last_ok_time = I->t;
    I->last_step_status = FM_OK;
    I->stop_defined = 0;
    I->t_stop = 0.0;
    I->anc_valid = 0;
    I->dirty = 1;
}

/* Consistency of the generated table; returns a reason or NULL. */
static const char *check_model(const fm_model *m) {
    int i;
    if (m->nvars < 1 || !m->vars || m->vars[0].kind != FM_TIME || m->vars[0].vr != 0)
        return "vars[0] must be time with value reference 0";
    for (i = 1; i < m->nvars; i++)
        if (m->vars[i].vr <= m->vars[i - 1].vr) return "vars are not sorted by value reference";
    for (i = 0; i < m->nvars; i++) {
        const fm_variable *v = &m->vars[i];
        int n = v->kind == FM_STATE || v->kind == FM_DERIVATIVE ? m->nx : v->kind == FM_INPUT ? m->nu
              : v->kind == FM_PARAMETER ? m->np : v->kind == FM_OUTPUT ? m->ny
              : v->kind == FM_SOLVER ? FM_SOLVER_COUNT : v->kind == FM_DISCRETE ? m->nd : 1;
        if (v->index < 0 || v->index >= n) return "a variable index is out of range";
    }
    if (m->nd < 0) return "nd < 0";
    if (m->nd > 0 && !m->update.eval) return "nd > 0 but update is NULL";
    if (m->nd > 0 && !(m->sample_period > 0 && isfinite(m->sample_period)))
        return "nd > 0 but sample_period is not positive";
    if (m->nd > 0 && !m->cs_only) return "nd > 0 but cs_only is 0 (samples exist in Co-Simulation only)";
    if (m->nx > 0 && !m->ode.eval) return "nx > 0 but ode is NULL";
    if (m->nz > 0 && (!m->solve.eval || !m->resid.eval || !m->z_guess))
        return "nz > 0 but solve, resid or z_guess is NULL";
    if (m->ny > 0 && !m->out.eval) return "ny > 0 but out is NULL";
    if (m->na > 0 && !m->asserts.eval) return "na > 0 but asserts is NULL";
    if (m->nb < 0 || (m->nb > 0 && (!m->branch.eval || !m->branch_sign))) return "nb > 0 but branch is NULL";
    return NULL;
}

fm_instance *fm_instantiate(int fmi, fm_type type, const char *func, const char *instance_name,
                            const char *token, const fm_callbacks *cb, int logging_on) {
    const fm_model *m = &FM_MODEL;
    const fm_kernel *kernels[11];
    long long sz_arg = 9, sz_res = 3, sz_iw = 0, sz_w = 0;
    size_t nd, off = 0;
    const char *bad;
    fm_instance *I;
    int i, nk = 0;
    /* FMI 3 with loggingOn = false: not even a failed instantiation calls logMessage */
    fm_callbacks quiet = *cb;
    const fm_callbacks *early = cb;
    if (fmi == 3 && !logging_on) { quiet.bridge = NULL; early = &quiet; }

    if (!instance_name) { log_early(early, "", "%s: instanceName is NULL", func); return NULL; }
    if (!token || strcmp(token, m->token) != 0) {
        log_early(early, instance_name, "%s: %s '%s' does not match this model's '%s' (model %s)", func,
                  fmi == 2 ? "fmuGUID" : "instantiationToken", token ? token : "(null)", m->token, m->name);
        return NULL;
    }
    if ((bad = check_model(m)) != NULL) {
        log_early(early, instance_name, "%s: inconsistent model table of %s: %s", func, m->name, bad);
        return NULL;
    }
    if (type == FM_MODEL_EXCHANGE && m->cs_only) {
        log_early(early, instance_name, "%s: %s provides Co-Simulation only, not Model Exchange (it has %d "
                  "discrete-time state%s sampled every %g s, which only its own Co-Simulation step performs)",
                  func, m->name, m->nd, m->nd == 1 ? "" : "s", m->sample_period);
        return NULL;
    }

    kernels[nk++] = &m->branch; kernels[nk++] = &m->solve; kernels[nk++] = &m->resid;
    kernels[nk++] = &m->ode; kernels[nk++] = &m->out; kernels[nk++] = &m->asserts;
    kernels[nk++] = &m->update; kernels[nk++] = &m->fwd; kernels[nk++] = &m->adj;
    kernels[nk++] = &m->closed; kernels[nk++] = &m->jac;
    for (i = 0; i < nk; i++) {
        long long a = 0, r = 0, iw = 0, w = 0;
        if (!kernels[i]->eval || !kernels[i]->work) continue;
        if (kernels[i]->work(&a, &r, &iw, &w)) {
            log_early(early, instance_name, "%s: work size query of kernel %d failed", func, i);
            return NULL;
        }
        if (a > sz_arg) sz_arg = a;
        if (r > sz_res) sz_res = r;
        if (iw > sz_iw) sz_iw = iw;
        if (w > sz_w) sz_w = w;
    }

    I = (fm_instance *)fm_alloc(cb, 1, sizeof *I);
    if (!I) { log_early(early, instance_name, "%s: out of memory", func); return NULL; }
    I->cb = *cb;
    I->m = m;
    I->fmi = fmi;
    I->type = type;
    I->logging_on = logging_on;
    I->log_mask = FM_LOG_ALL;
    I->state = FM_S_INSTANTIATED;

    nd = 2u * m->nx + m->nu + 3u * m->np + m->ny + FM_SOLVER_COUNT  /* x xdot u p p_default pk y s */
       + 5u * m->nz + m->na                                          /* z zs ztry zc r, a */
       + (4u + FM_NSTAGE) * m->nx + m->nz + m->ny                    /* x0 xdot0 xs x5 k[], z0 y0 */
       + 3u * m->nx + 2u * m->nu + 2u * m->np + m->ny                 /* dx dxdot bx du bu dp bp dy */
       + 3u * m->nd                                                   /* xd xd0 xdn */
       + 2u * (size_t)m->nx * (size_t)m->nx + (4u + FM_ROS_NSTAGE) * m->nx  /* jac lu, ros_* */
       + 3u * m->nx + m->np + m->nz + (size_t)m->nb                   /* anc_x xk x_default anc_p anc_z bv */
       + (2u * FM_EX_COLS + 3u) * m->nx                               /* ex_row[][], ex_y ex_d ex_f */
       + (2u + FM_XP_P + FM_XP_LEVELS + 1u) * (size_t)(m->nx + 1) * (size_t)(m->nx + 1)  /* xp_ matrices */
       + (3u * FM_XP_P + 6u) * (size_t)(m->nx + 1)                   /* xp_x xp_y xp_b, xp_ vectors */
       + (size_t)m->nx * (size_t)m->nx + m->np;                       /* xp_phi1 xp_p */
    I->name = (char *)fm_alloc(cb, strlen(instance_name) + 1, 1);
    I->block = (double *)fm_alloc(cb, nd, sizeof(double));
    I->vx = (const fm_variable **)fm_alloc(cb, 2u * m->nx + m->nu + m->np + m->ny + m->nd,
                                           sizeof(fm_variable *));
    I->arg = (const double **)fm_alloc(cb, (size_t)sz_arg, sizeof(double *));
    I->res = (double **)fm_alloc(cb, (size_t)sz_res, sizeof(double *));
    I->iw = (long long *)fm_alloc(cb, (size_t)sz_iw, sizeof(long long));
    I->w = (double *)fm_alloc(cb, (size_t)sz_w, sizeof(double));
    I->piv = (int *)fm_alloc(cb, (size_t)m->nx, sizeof(int));
    I->warned = (unsigned char *)fm_alloc(cb, (size_t)m->nvars, 1);
    I->bounded = (int *)fm_alloc(cb, (size_t)m->nvars, sizeof(int));
    I->value = (double **)fm_alloc(cb, (size_t)m->nvars, sizeof(double *));
    if (!I->name || !I->block || !I->vx || !I->arg || !I->res || !I->iw || !I->w || !I->piv || !I->warned ||
        !I->bounded || !I->value) {
        log_early(early, instance_name, "%s: out of memory", func);
        fm_free_instance(I);
        return NULL;
    }
    strcpy(I->name, instance_name);

#define TAKE(ptr, n) do { (ptr) = I->block + off; off += (size_t)(n); } while (0)
    TAKE(I->x, m->nx); TAKE(I->xdot, m->nx); TAKE(I->u, m->nu); TAKE(I->p, m->np);
    TAKE(I->p_default, m->np); TAKE(I->pk, m->np); TAKE(I->y, m->ny); TAKE(I->s, FM_SOLVER_COUNT);
    TAKE(I->z, m->nz); TAKE(I->zs, m->nz); TAKE(I->ztry, m->nz); TAKE(I->zc, m->nz); TAKE(I->r, m->nz);
    TAKE(I->a, m->na);
    TAKE(I->x0, m->nx); TAKE(I->xdot0, m->nx); TAKE(I->xs, m->nx); TAKE(I->x5, m->nx);
    for (i = 0; i < FM_NSTAGE; i++) TAKE(I->k[i], m->nx);
    TAKE(I->z0, m->nz); TAKE(I->y0, m->ny);
    TAKE(I->dx, m->nx); TAKE(I->dxdot, m->nx); TAKE(I->bx, m->nx); TAKE(I->du, m->nu);
    TAKE(I->bu, m->nu); TAKE(I->dp, m->np); TAKE(I->bp, m->np); TAKE(I->dy, m->ny);
    TAKE(I->xd, m->nd); TAKE(I->xd0, m->nd); TAKE(I->xdn, m->nd);
    TAKE(I->jac, (size_t)m->nx * (size_t)m->nx); TAKE(I->lu, (size_t)m->nx * (size_t)m->nx);
    for (i = 0; i < FM_ROS_NSTAGE; i++) TAKE(I->ros_u[i], m->nx);
    TAKE(I->ros_ft, m->nx); TAKE(I->ros_f, m->nx); TAKE(I->ros_y, m->nx); TAKE(I->ros_rhs, m->nx);
    TAKE(I->anc_x, m->nx); TAKE(I->xk, m->nx); TAKE(I->x_default, m->nx); TAKE(I->anc_p, m->np);
    TAKE(I->anc_z, m->nz); TAKE(I->bv, m->nb);
    for (i = 0; i < 2 * FM_EX_COLS; i++) TAKE(I->ex_row[i / FM_EX_COLS][i % FM_EX_COLS], m->nx);
    TAKE(I->ex_y, m->nx); TAKE(I->ex_d, m->nx); TAKE(I->ex_f, m->nx);
    {
        size_t n1 = (size_t)m->nx + 1;
        TAKE(I->xp_a, n1 * n1); TAKE(I->xp_t, n1 * n1);
        I->xp_phi[0] = NULL;
        for (i = 1; i <= FM_XP_P; i++) TAKE(I->xp_phi[i], n1 * n1);
        for (i = 0; i <= FM_XP_LEVELS; i++) TAKE(I->xp_e[i], n1 * n1);
        TAKE(I->xp_x, n1 * FM_XP_P); TAKE(I->xp_y, n1 * FM_XP_P); TAKE(I->xp_b, n1 * FM_XP_P);
        TAKE(I->xp_f, n1); TAKE(I->xp_w, n1); TAKE(I->xp_d2, n1); TAKE(I->xp_d3, n1); TAKE(I->xp_u, n1);
        TAKE(I->xp_d, n1);
        TAKE(I->xp_phi1, (size_t)m->nx * (size_t)m->nx); TAKE(I->xp_p, m->np);
        I->xp_cached = 0;
    }
#undef TAKE

    I->vdx = I->vx + m->nx;
    I->vu = I->vdx + m->nx;
    I->vp = I->vu + m->nu;
    I->vy = I->vp + m->np;
    I->vxd = I->vy + m->ny;
    for (i = 0; i < m->nvars; i++) {
        const fm_variable *v = &m->vars[i];
        switch (v->kind) {
        case FM_STATE:      I->vx[v->index] = v; break;
        case FM_DERIVATIVE: I->vdx[v->index] = v; break;
        case FM_INPUT:      I->vu[v->index] = v; break;
        case FM_PARAMETER:  I->vp[v->index] = v; I->p_default[v->index] = v->start; break;
        case FM_OUTPUT:     I->vy[v->index] = v; break;
        case FM_DISCRETE:   I->vxd[v->index] = v; break;
        default: break;
        }
        if ((v->kind == FM_STATE || v->kind == FM_DERIVATIVE || v->kind == FM_OUTPUT ||
             v->kind == FM_DISCRETE) && (v->has_min || v->has_max))
            I->bounded[I->nbounded++] = i;
        I->value[i] = var_ptr(I, v);
    }
    I->vr_direct = 1;
    for (i = 0; i < m->nvars; i++)
        if (m->vars[i].vr != (unsigned int)i) I->vr_direct = 0;
    set_start_values(I);
    return I;
}

void fm_free_instance(fm_instance *I) {
    fm_callbacks cb;
    if (!I) return;
    cb = I->cb;
    while (I->states) {                 /* FMU states the importer did not free */
        fm_fmu_state *S = I->states;
        I->states = S->next;
        memset(S->magic, 0, sizeof S->magic);
        fm_dealloc(&cb, S);
    }
    fm_dealloc(&cb, I->name);
    fm_dealloc(&cb, I->block);
    fm_dealloc(&cb, (void *)I->vx);
    fm_dealloc(&cb, (void *)I->arg);
    fm_dealloc(&cb, I->res);
    fm_dealloc(&cb, I->iw);
    fm_dealloc(&cb, I->w);
    fm_dealloc(&cb, I->piv);
    fm_dealloc(&cb, I->warned);
    fm_dealloc(&cb, I->bounded);
    fm_dealloc(&cb, (void *)I->value);
    fm_dealloc(&cb, I);
}

fm_status fm_reset(fm_instance *I) {
    set_start_values(I);
    memset(I->warned, 0, (size_t)I->m->nvars);
    I->state = FM_S_INSTANTIATED;
    return FM_OK;
}

/* ======================================================================== */
/* initialization                                                           */
/* ======================================================================== */

fm_status fm_setup_experiment(fm_instance *I, const char *func, int tolerance_defined,
                              double tolerance, double start_time, int stop_defined, double stop_time) {
    fm_status st = FM_OK;
    if (!isfinite(start_time)) {
        fm_log(I, FM_ERROR, "%s: startTime = %g is not finite", func, start_time);
        return FM_ERROR;
    }
    if (stop_defined && !(isfinite(stop_time) && stop_time >= start_time)) {
        fm_log(I, FM_ERROR, "%s: stopTime = %g must be finite and not before startTime = %g", func,
               stop_time, start_time);
        return FM_ERROR;
    }
    if (tolerance_defined && !(tolerance > 0 && isfinite(tolerance))) {
        fm_log(I, FM_ERROR, "%s: tolerance = %g must be positive", func, tolerance);
        return FM_ERROR;
    }
    if (tolerance_defined && !I->solver_set[FM_SOLVER_RTOL]) {
        double used = fmin(fmax(tolerance, FM_RTOL_MIN), FM_RTOL_MAX);
        if (used != tolerance) {
            fm_log(I, FM_WARNING, "%s: tolerance = %g is outside [%g, %g]; the integrator uses %g",
                   func, tolerance, FM_RTOL_MIN, FM_RTOL_MAX, used);
            st = FM_WARNING;
        }
        I->s[FM_SOLVER_RTOL] = used;
    }
    I->stop_defined = stop_defined;
    I->t_stop = stop_defined ? stop_time : 0.0;
    I->t = start_time;
    I->t_start = start_time;   /* first sample instant */
    I->last_ok_time = start_time;
    I->dirty = 1;
    return st;
}

fm_status fm_enter_initialization(fm_instance *I, const char *func) {
    I->dirty = 1;
    if (update_quiet(I)) {
        fm_log(I, FM_ERROR, "%s: %s", func, I->msg);
        return FM_ERROR;
    }
    I->state = FM_S_INIT;
    return check_bounds(I, func);
}

fm_status fm_exit_initialization(fm_instance *I, const char *func, int next_state) {
    I->dirty = 1;   /* parameters, start values and inputs may have changed in initialization mode */
    if (update_quiet(I)) {
        fm_log(I, FM_ERROR, "%s: %s", func, I->msg);
        return FM_ERROR;
    }
    I->state = next_state;
    I->h_next = 0;
    I->last_ok_time = I->t;
    return check_bounds(I, func);
}

/* ======================================================================== */
/* set / get                                                                */
/* ======================================================================== */

/* Is value within the tolerance of v's bounds (see FM_BOUND_TOL)? */
static int within_bounds(const fm_variable *v, double value) {
    if (v->has_min && value < v->min - FM_BOUND_TOL * fmax(1.0, fabs(v->min))) return 0;
    if (v->has_max && value > v->max + FM_BOUND_TOL * fmax(1.0, fabs(v->max))) return 0;
    return 1;
}

/* Can value be stored into v now? FM_OK or FM_WARNING: yes (a warning has
 * been logged); FM_ERROR: no, the reason has been logged. */
static fm_status settable(fm_instance *I, const char *func, const fm_variable *v, double value) {
    const int early = FM_S_INSTANTIATED | FM_S_INIT;
    const int tunable = early | FM_S_EVENT | FM_S_STEP;
    int tolerant = 0;   /* bounds: 1 warn beyond the tolerance (signals), 0 error (settings) */
    switch (v->kind) {
    case FM_TIME:
        fm_log(I, FM_ERROR, "%s: %s (value reference %u) is the independent variable; use fmi%dSetTime "
               "or the arguments of fmi%d%s", func, v->name, v->vr, I->fmi, I->fmi,
               I->fmi == 2 ? "SetupExperiment" : "EnterInitializationMode");
        return FM_ERROR;
    case FM_STATE:
        /* initial = "exact": the start value may be set before initialization
         * ends. Model Exchange also accepts it in event and continuous-time
         * mode, as fmiSetContinuousStates of that one element (a
         * compatibility behaviour for importers such as CasADi's DaeBuilder,
         * which set states this way; the Reference FMUs accept it too). */
        if (!(I->state & early) &&
            !(I->type == FM_MODEL_EXCHANGE && (I->state & (FM_S_EVENT | FM_S_CONT)))) {
            fm_log(I, FM_ERROR, "%s: %s is a continuous state; in state %s it cannot be set (its start "
                   "value may be set before fmi%dExitInitializationMode, a Model Exchange instance "
                   "also accepts it in event and continuous-time mode)", func, v->name,
                   state_name(I, I->state), I->fmi);
            return FM_ERROR;
        }
        tolerant = 1;
        break;
    case FM_DERIVATIVE:
    case FM_OUTPUT:
        fm_log(I, FM_ERROR, "%s: %s is calculated and cannot be set", func, v->name);
        return FM_ERROR;
    case FM_DISCRETE:
        /* initial = "exact": its start value may be changed before initialization ends */
        if (!(I->state & early)) {
            fm_log(I, FM_ERROR, "%s: %s is a discrete-time state; it changes only at its sample instants "
                   "and cannot be set in state %s (only its start value, before fmi%dExitInitializationMode)",
                   func, v->name, state_name(I, I->state), I->fmi);
            return FM_ERROR;
        }
        break;
    case FM_PARAMETER:
    case FM_SOLVER:
        if (v->kind == FM_PARAMETER && !v->tunable && !(I->state & early)) {
            fm_log(I, FM_ERROR, "%s: parameter %s is fixed and cannot be set in state %s", func, v->name,
                   state_name(I, I->state));
            return FM_ERROR;
        }
        if (!(I->state & tunable)) {
            fm_log(I, FM_ERROR, "%s: tunable parameter %s cannot be set in state %s", func, v->name,
                   state_name(I, I->state));
            return FM_ERROR;
        }
        break;
    case FM_INPUT:
        tolerant = 1;
        break;
    }
    if (!isfinite(value)) {
        fm_log(I, FM_ERROR, "%s: %s = %g is not finite", func, v->name, value);
        return FM_ERROR;
    }
    if (tolerant) {
        /* FMI 3.0, 2.2.6.3: solvers do not guarantee bounds; an input (or a
         * state value) slightly outside them is accepted silently, one beyond
         * the tolerance is used with a warning, once per variable */
        size_t iv = (size_t)(v - I->m->vars);
        if (within_bounds(v, value) || I->warned[iv]) return FM_OK;
        I->warned[iv] = 1;
        fm_log(I, FM_WARNING, "%s: %s = %g is %s its %s %g by more than the tolerance (%g relative); "
               "the value is used (further violations of this bound are not reported)", func, v->name,
               value, v->has_min && value < v->min ? "below" : "above",
               v->has_min && value < v->min ? "minimum" : "maximum",
               v->has_min && value < v->min ? v->min : v->max, FM_BOUND_TOL);
        return FM_WARNING;
    }
    if (v->kind == FM_SOLVER && v->index == FM_SOLVER_RTOL && !(value > 0)) {
        fm_log(I, FM_ERROR, "%s: %s = %g must be positive", func, v->name, value);
        return FM_ERROR;
    }
    if (v->kind == FM_SOLVER && v->index == FM_SOLVER_RTOL && !(value >= FM_RTOL_MIN && value <= FM_RTOL_MAX)) {
        fm_log(I, FM_ERROR, "%s: %s = %g is outside [%g, %g]", func, v->name, value, FM_RTOL_MIN, FM_RTOL_MAX);
        return FM_ERROR;
    }
    if (v->kind == FM_SOLVER && v->index == FM_SOLVER_METHOD) {
        if (value != 0 && value != 1 && value != 2 && value != 3) {
            fm_log(I, FM_ERROR, "%s: %s = %g must be 0 (Dormand-Prince 5(4), explicit), 1 (RODAS3, "
                   "L-stable Rosenbrock method for stiff models), 2 (extrapolated linearly implicit "
                   "Euler, for stiff models) or 3 (exponential Rosenbrock method exprb43, for stiff "
                   "models)", func, v->name, value);
            return FM_ERROR;
        }
        if (value >= 1 && !I->m->fwd.eval && !I->m->jac.eval) {
            fm_log(I, FM_ERROR, "%s: %s = %g needs the Jacobian, but this model provides no directional "
                   "derivatives", func, v->name, value);
            return FM_ERROR;
        }
    }
    if (v->has_min && value < v->min) {
        fm_log(I, FM_ERROR, "%s: %s = %g is below its minimum %g", func, v->name, value, v->min);
        return FM_ERROR;
    }
    if (v->has_max && value > v->max) {
        fm_log(I, FM_ERROR, "%s: %s = %g is above its maximum %g", func, v->name, value, v->max);
        return FM_ERROR;
    }
    return FM_OK;
}

fm_status fm_set_real(fm_instance *I, const char *func, const unsigned int vr[], size_t n,
                      const double value[]) {
    fm_status st = FM_OK;
    int calls;
    size_t i;
    /* check everything first: a rejected call changes nothing (the warned
     * flags of a rejected call stay set: its warnings were delivered) */
    for (i = 0; i < n; i++) {
        const fm_variable *v = lookup(I, func, vr[i]);
        fm_status si;
        if (!v) return FM_ERROR;
        si = settable(I, func, v, value[i]);
        if (si > FM_WARNING) return FM_ERROR;
        if (si > st) st = si;
    }
    calls = fm_logging_calls(I);
    for (i = 0; i < n; i++) {
        const fm_variable *v = find_var(I->m, vr[i]);
        *I->value[v - I->m->vars] = value[i];
        if (v->kind == FM_SOLVER) I->solver_set[v->index] = 1;
        if (calls) fm_log_call(I, "%s: %s = %.17g", func, v->name, value[i]);
    }
    if (n > 0) I->dirty = 1;
    return st;
}

fm_status fm_get_real(fm_instance *I, const char *func, const unsigned int vr[], size_t n,
                      double value[]) {
    fm_status st = FM_OK;
    int need = 0, calls;
    size_t i;
    if (I->dirty) {   /* calculated values requested? then evaluate first */
        for (i = 0; i < n; i++) {
            const fm_variable *v = lookup(I, func, vr[i]);
            if (!v) return FM_ERROR;
            if (v->kind == FM_DERIVATIVE || v->kind == FM_OUTPUT) need = 1;
        }
        if (need) {
            st = fm_refresh(I, func);
            if (st > FM_WARNING) return st;
        }
    }
    calls = fm_logging_calls(I);
    if (!calls) {   /* the common case: value references numbered as generated, no trace */
        const fm_model *m = I->m;
        if (I->vr_direct) {
            const unsigned int nv = (unsigned int)m->nvars;
            double *const *val = I->value;
            for (i = 0; i < n && vr[i] < nv; i++) value[i] = *val[vr[i]];
        } else {
            for (i = 0; i < n && vr[i] < (unsigned int)m->nvars && m->vars[vr[i]].vr == vr[i]; i++)
                value[i] = *I->value[vr[i]];
        }
        if (i == n) return st;
    }
    for (i = 0; i < n; i++) {
        const fm_variable *v = lookup(I, func, vr[i]);
        if (!v) return FM_ERROR;
        value[i] = *I->value[v - I->m->vars];
        if (calls) fm_log_call(I, "%s: %s = %.17g", func, v->name, value[i]);
    }
    return st;
}

fm_status fm_no_variables(fm_instance *I, const char *func, const char *type_name,
                          const unsigned int vr[], size_t n) {
    if (n == 0) return FM_OK;
    fm_log(I, FM_ERROR, "%s: this model has no %s variables (value reference %u)", func, type_name, vr[0]);
    return FM_ERROR;
}

/* ======================================================================== */
/* model exchange                                                           */
/* ======================================================================== */

static int count_ok(fm_instance *I, const char *func, size_t n, int expected, const char *what) {
    if (n == (size_t)expected) return 1;
    fm_log(I, FM_ERROR, "%s: expected %d %s, got %zu", func, expected, what, n);
    return 0;
}

fm_status fm_set_time(fm_instance *I, const char *func, double t) {
    if (!isfinite(t)) {
        fm_log(I, FM_ERROR, "%s: time = %g is not finite", func, t);
        return FM_ERROR;
    }
    if (t != I->t) I->dirty = 1;
    I->t = t;
    return FM_OK;
}

fm_status fm_set_states(fm_instance *I, const char *func, const double x[], size_t nx) {
    char buf[32];
    int i;
    if (!count_ok(I, func, nx, I->m->nx, "states")) return FM_ERROR;
    for (i = 0; i < I->m->nx; i++) {
        if (!isfinite(x[i])) {
            fm_log(I, FM_ERROR, "%s: %s = %g is not finite", func, xname(I, i, buf, sizeof buf), x[i]);
            return FM_ERROR;
        }
    }
    if (nx > 0) {
        memcpy(I->x, x, nx * sizeof(double));
        I->dirty = 1;
    }
    return FM_OK;
}

fm_status fm_get_states(fm_instance *I, const char *func, double x[], size_t nx) {
    fm_status st = FM_OK;
    if (!count_ok(I, func, nx, I->m->nx, "states")) return FM_ERROR;
    if (nx > 0) memcpy(x, I->x, nx * sizeof(double));
    return st;
}

fm_status fm_get_derivatives(fm_instance *I, const char *func, double xdot[], size_t nx) {
    fm_status st;
    if (!count_ok(I, func, nx, I->m->nx, "states")) return FM_ERROR;
    st = fm_refresh(I, func);
    if (st > FM_WARNING) return st;
    if (nx > 0) memcpy(xdot, I->xdot, nx * sizeof(double));
    return st;
}

fm_status fm_get_nominals(fm_instance *I, const char *func, double nominal[], size_t nx) {
    size_t i;
    if (!count_ok(I, func, nx, I->m->nx, "states")) return FM_ERROR;
    for (i = 0; i < nx; i++) nominal[i] = I->m->x_nominal ? I->m->x_nominal[i] : 1.0;
    return FM_OK;
}

fm_status fm_get_event_indicators(fm_instance *I, const char *func, double g[], size_t ng) {
    (void)g;
    return count_ok(I, func, ng, 0, "event indicators") ? FM_OK : FM_ERROR;
}

/* ======================================================================== */
/* co-simulation: Dormand-Prince 5(4)                                       */
/* ======================================================================== */

static const double DP_C[FM_NSTAGE] = { 0, 1.0 / 5, 3.0 / 10, 4.0 / 5, 8.0 / 9, 1, 1 };
static const double DP_A[FM_NSTAGE][FM_NSTAGE - 1] = {
    { 0 },
    { 1.0 / 5 },
    { 3.0 / 40, 9.0 / 40 },
    { 44.0 / 45, -56.0 / 15, 32.0 / 9 },
    { 19372.0 / 6561, -25360.0 / 2187, 64448.0 / 6561, -212.0 / 729 },
    { 9017.0 / 3168, -355.0 / 33, 46732.0 / 5247, 49.0 / 176, -5103.0 / 18656 },
    { 35.0 / 384, 0, 500.0 / 1113, 125.0 / 192, -2187.0 / 6784, 11.0 / 84 } };
/* error weights: 5th-order minus 4th-order solution */
static const double DP_E[FM_NSTAGE] = {
    71.0 / 57600, 0, -71.0 / 16695, 71.0 / 1920, -17253.0 / 339200, 22.0 / 525, -1.0 / 40 };

static double atol_of(const fm_instance *I, int i) {
    double nom = I->m->x_nominal ? fabs(I->m->x_nominal[i]) : 1.0;
    return I->s[FM_SOLVER_RTOL] * (nom > 0 ? nom : 1.0);
}

/* One trial step of size h from (t, x = I->x, k[0]); stage z's are warm-started
 * in I->zs. Result: I->x5, k[6] = f(t + h, x5), scaled error norm *err.
 * Returns 1 (I->msg set) if a stage could not be evaluated. */
static int dp_step(fm_instance *I, double t, double h, double *err) {
    int nx = I->m->nx, s, j, i;
    double sum = 0;
    for (s = 1; s < FM_NSTAGE; s++) {
        double *xs = s == FM_NSTAGE - 1 ? I->x5 : I->xs;
        for (i = 0; i < nx; i++) {
            double acc = 0;
            for (j = 0; j < s; j++) acc += DP_A[s][j] * I->k[j][i];
            xs[i] = I->x[i] + h * acc;
        }
        if (evaluate_stage(I, s == FM_NSTAGE - 1 ? t + h : t + DP_C[s] * h, xs, I->zs, I->k[s]))
            return 1;
    }
    for (i = 0; i < nx; i++) {
        double e = 0, sc;
        for (j = 0; j < FM_NSTAGE; j++) e += DP_E[j] * I->k[j][i];
        sc = atol_of(I, i) + I->s[FM_SOLVER_RTOL] * fmax(fabs(I->x[i]), fabs(I->x5[i]));
        sum += (h * e / sc) * (h * e / sc);
    }
    *err = sqrt(sum / nx);
    return 0;
}

/* Size of the first step: ~1% of the time scale of the solution, from x and
 * f(t, x) = I->k[0]. */
static double first_step(const fm_instance *I) {
    int nx = I->m->nx, i;
    double d0 = 0, d1 = 0;
    for (i = 0; i < nx; i++) {
        double sc = atol_of(I, i) + I->s[FM_SOLVER_RTOL] * fabs(I->x[i]);
        d0 += (I->x[i] / sc) * (I->x[i] / sc);
        d1 += (I->k[0][i] / sc) * (I->k[0][i] / sc);
    }
    d0 = sqrt(d0 / nx); d1 = sqrt(d1 / nx);
    return (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
}

/* 1 (I->msg set) if the internal step number `steps` of this fmiDoStep exceeds
 * FM_MAX_STEPS (every integrator). */
static int out_of_steps(fm_instance *I, int steps, double tend, double t, double h) {
    if (steps <= FM_MAX_STEPS) return 0;
    snprintf(I->msg, sizeof I->msg, "more than %d internal steps needed between t = %g and %g "
             "(reached t = %g with step size %g)", FM_MAX_STEPS, I->t, tend, t, h);
    return 1;
}

/* A trial step failed (I->msg says why): count it, retry with a quarter of the
 * step; 1 (I->msg set) if that is below hmin (every integrator). */
static int retry_smaller(fm_instance *I, double *h, double hmin, double t) {
    char why[sizeof I->msg];
    I->n_rejected++;
    *h *= 0.25;
    if (*h >= hmin) return 0;
    memcpy(why, I->msg, sizeof why);
    snprintf(I->msg, sizeof I->msg, "%.700s (step size underflow at t = %g)", why, t);
    return 1;
}

/* A trial step of a stiff method is accepted: x5, the stage z's and f there
 * (ros_f) become the current point. */
static void accept_point(fm_instance *I) {
    memcpy(I->x, I->x5, (size_t)I->m->nx * sizeof(double));
    memcpy(I->z, I->zs, (size_t)I->m->nz * sizeof(double));
    memcpy(I->k[0], I->ros_f, (size_t)I->m->nx * sizeof(double));
    I->n_accepted++;
}

/* 1 (I->msg set) if the next step size h fell below hmin before tend. */
static int underflow(fm_instance *I, double h, double hmin, double t, double tend, double err) {
    if (!(h < hmin && t < tend)) return 0;
    snprintf(I->msg, sizeof I->msg, "step size underflow at t = %g (h = %g, error norm %g)", t, h, err);
    return 1;
}

/* Integrate I->x, I->z from I->t to tend with Dormand-Prince 5(4).
 * Returns 1 with I->msg on failure. */
static int integrate_dp(fm_instance *I, double tend) {
    const fm_model *m = I->m;
    int nx = m->nx, steps = 0;
    double t = I->t, h = I->h_next, err;

    memcpy(I->k[0], I->xdot, (size_t)nx * sizeof(double));   /* f(t, x): I is up to date */
    if (!(h > 0)) h = first_step(I);
    while (t < tend) {
        double hmin = 16 * DBL_EPSILON * fmax(1.0, fabs(t)), fac;
        int last = 0;
        if (out_of_steps(I, ++steps, tend, t, h)) return 1;
        if (t + h > tend - hmin) { h = tend - t; last = 1; }
        memcpy(I->zs, I->z, (size_t)m->nz * sizeof(double));
        if (dp_step(I, t, h, &err)) {           /* a stage failed: retry smaller */
            if (retry_smaller(I, &h, hmin, t)) return 1;
            continue;
        }
        fac = err > 0 ? fmin(5.0, fmax(0.2, 0.9 * pow(err, -0.2))) : 5.0;
        if (err <= 1) {                         /* accept */
            t = last ? tend : t + h;
            memcpy(I->x, I->x5, (size_t)nx * sizeof(double));
            memcpy(I->z, I->zs, (size_t)m->nz * sizeof(double));
            memcpy(I->k[0], I->k[FM_NSTAGE - 1], (size_t)nx * sizeof(double));   /* FSAL */
            I->n_accepted++;
        } else {
            I->n_rejected++;
        }
        h *= fac;
        if (underflow(I, h, hmin, t, tend, err)) return 1;
    }
    I->t = tend;
    I->h_next = h;
    return 0;
}

/* ======================================================================== */
/* co-simulation: RODAS3, an L-stable Rosenbrock method for stiff models    */
/* ======================================================================== */

/* RODAS3 from A. Sandu, J. G. Verwer, J. G. Blom, E. J. Spee, G. R. Carmichael,
 * F. A. Potra, "Benchmarking stiff ODE solvers for atmospheric chemistry
 * problems II: Rosenbrock solvers", Atmospheric Environment 31(20),
 * 3459-3472 (1997): 4 stages, order 3 with an embedded order-2 solution, both
 * L-stable and stiffly accurate. Coefficients of the transformed form
 * (E. Hairer, G. Wanner, Solving Ordinary Differential Equations II, 2nd ed.,
 * Springer 1996, section IV.7, eq. (7.25)):
 *   (I / (h gamma) - J) U_s = f(t + alpha_s h, x + sum_j a_sj U_j)
 *                             + sum_j (c_sj / h) U_j + gamma_s h df/dt,
 *   x_new = x + sum_s m_s U_s,   error estimate sum_s e_s U_s,
 * with J = df/dx at (t, x). (In the classical form gamma_ii = 1/2, b = (5/6,
 * -1/6, -1/6, 1/2), bhat = (3/4, -1/4, 1/2, 0).) */
static const double ROS_GAMMA = 0.5;
static const double ROS_A[FM_ROS_NSTAGE][FM_ROS_NSTAGE - 1] = {
    { 0 }, { 0 }, { 2, 0 }, { 2, 0, 1 } };
static const double ROS_C[FM_ROS_NSTAGE][FM_ROS_NSTAGE - 1] = {
    { 0 }, { 4 }, { 1, -1 }, { 1, -1, -8.0 / 3 } };
static const double ROS_M[FM_ROS_NSTAGE] = { 2, 0, 1, 1 };
static const double ROS_E[FM_ROS_NSTAGE] = { 0, 0, 0, 1 };
static const double ROS_ALPHA[FM_ROS_NSTAGE] = { 0, 0, 1, 1 };        /* sum_j alpha_sj */
static const double ROS_GAMMA_S[FM_ROS_NSTAGE] = { 0.5, 1.5, 0, 0 };  /* sum_j gamma_sj */
static const int ROS_NEWF[FM_ROS_NSTAGE] = { 0, 0, 1, 1 };  /* 0: f of the previous stage (stage 1: f(t, x)) */

/* LU factorization with partial pivoting of the n x n column-major matrix a,
 * in place (unit lower triangle L below the diagonal, U on and above; at step
 * k rows k and piv[k] were swapped). Returns 0, or k + 1 if column k has no
 * usable pivot (zero or not finite). */
static int lu_factor(double *a, int n, int *piv) {
    int i, j, k;
    for (k = 0; k < n; k++) {
        int p = k;
        double amax = fabs(a[k + (size_t)k * n]);
        for (i = k + 1; i < n; i++) {
            if (fabs(a[i + (size_t)k * n]) > amax) {
                amax = fabs(a[i + (size_t)k * n]);
                p = i;
            }
        }
        piv[k] = p;
        if (!(amax > 0) || !isfinite(amax)) return k + 1;
        if (p != k) {
            for (j = 0; j < n; j++) {
                double tmp = a[k + (size_t)j * n];
                a[k + (size_t)j * n] = a[p + (size_t)j * n];
                a[p + (size_t)j * n] = tmp;
            }
        }
        for (i = k + 1; i < n; i++) a[i + (size_t)k * n] /= a[k + (size_t)k * n];
        for (j = k + 1; j < n; j++) {
            double akj = a[k + (size_t)j * n];
            if (akj == 0) continue;
            for (i = k + 1; i < n; i++) a[i + (size_t)j * n] -= a[i + (size_t)k * n] * akj;
        }
    }
    return 0;
}

/* Solve (LU) x = b in place, with the factors and interchanges of lu_factor. */
static void lu_solve(const double *a, int n, const int *piv, double *b) {
    int i, k;
    for (k = 0; k < n; k++) {
        if (piv[k] != k) {
            double tmp = b[k];
            b[k] = b[piv[k]];
            b[piv[k]] = tmp;
        }
    }
    for (k = 0; k < n; k++)
        for (i = k + 1; i < n; i++) b[i] -= a[i + (size_t)k * n] * b[k];
    for (k = n - 1; k >= 0; k--) {
        b[k] /= a[k + (size_t)k * n];
        for (i = 0; i < k; i++) b[i] -= a[i + (size_t)k * n] * b[k];
    }
}

/* I->jac = d xdot / d x at (t, x, z), exact: one call of the generated jac
 * kernel, or (models without it) one column per call of the fwd kernel (z
 * eliminated there by the implicit function theorem). Returns 1 with I->msg
 * set on failure. */
static int jacobian(fm_instance *I, double t, const double *x, const double *z) {
    const fm_model *m = I->m;
    const double *args[9];
    double *res[2];
    char buf[32];
    int nx = m->nx, i, j;
    if (m->jac.eval) {   /* the generated Jacobian kernel: all columns in one call */
        base_args(I, args, &t, x, I->p, z);
        if (call(I, &m->jac, args, 6, &I->jac, 1)) {
            snprintf(I->msg, sizeof I->msg, "the Jacobian could not be evaluated at t = %g", t);
            return 1;
        }
        for (j = 0; j < nx; j++)
            for (i = 0; i < nx; i++)
                if (!isfinite(I->jac[i + (size_t)j * nx])) {
                    snprintf(I->msg, sizeof I->msg, "the Jacobian element d der(%s) / d %s is not finite at "
                             "t = %g", xname(I, i, buf, sizeof buf), I->vx[j] ? I->vx[j]->name : "?", t);
                    return 1;
                }
        I->n_jac++;
        return 0;
    }
    memset(I->dx, 0, (size_t)nx * sizeof(double));
    memset(I->du, 0, (size_t)m->nu * sizeof(double));
    memset(I->dp, 0, (size_t)m->np * sizeof(double));
    base_args(I, args, &t, x, I->p, z);
    args[6] = I->dx; args[7] = I->du; args[8] = I->dp;
    res[1] = I->dy;
    for (j = 0; j < nx; j++) {
        double *col = I->jac + (size_t)j * nx;
        I->dx[j] = 1;
        res[0] = col;
        if (call(I, &m->fwd, args, 9, res, 2)) {
            snprintf(I->msg, sizeof I->msg, "the Jacobian could not be evaluated at t = %g", t);
            return 1;
        }
        I->dx[j] = 0;
        for (i = 0; i < nx; i++) {
            if (!isfinite(col[i])) {
                snprintf(I->msg, sizeof I->msg, "the Jacobian element d der(%s) / d %s is not finite at t = %g",
                         xname(I, i, buf, sizeof buf), I->vx[j] ? I->vx[j]->name : "?", t);
                return 1;
            }
        }
    }
    I->n_jac++;
    return 0;
}

/* I->ros_ft = df/dt at (t, x) by a forward difference (the kernels have no
 * time seed; zero for autonomous models), f0 = f(t, x); z warm-started in
 * I->zs. Returns 1 with I->msg set on failure. */
static int time_derivative(fm_instance *I, double t, const double *x, const double *f0) {
    int i;
    double dt = sqrt(DBL_EPSILON) * fmax(1.0, fabs(t)), tp = t + dt;
    dt = tp - t;   /* exactly representable */
    if (evaluate_stage(I, tp, x, I->zs, I->ros_ft)) return 1;
    for (i = 0; i < I->m->nx; i++) I->ros_ft[i] = (I->ros_ft[i] - f0[i]) / dt;
    return 0;
}

/* One trial RODAS3 step of size h from (t, x = I->x) with f(t, x) = I->k[0],
 * J = I->jac and df/dt = I->ros_ft; stage z's are warm-started in I->zs.
 * Result: I->x5 and the scaled error norm *err. Returns 1 (I->msg set) if the
 * iteration matrix is singular or a stage could not be evaluated. */
static int ros_step(fm_instance *I, double t, double h, double *err) {
    int nx = I->m->nx, s, j, i, bad;
    size_t nn = (size_t)nx * (size_t)nx;
    double ghinv = 1 / (h * ROS_GAMMA), sum = 0;
    const double *f = I->k[0];
    char buf[32];

    for (i = 0; i < (int)nn; i++) I->lu[i] = -I->jac[i];
    for (i = 0; i < nx; i++) I->lu[i + (size_t)i * nx] += ghinv;
    if ((bad = lu_factor(I->lu, nx, I->piv)) != 0) {
        snprintf(I->msg, sizeof I->msg, "the Rosenbrock iteration matrix I/(h gamma) - J is singular "
                 "(column %d) at t = %g with h = %g", bad - 1, t, h);
        return 1;
    }
    for (s = 0; s < FM_ROS_NSTAGE; s++) {
        double *u = I->ros_u[s];
        if (ROS_NEWF[s]) {
            for (i = 0; i < nx; i++) {
                double acc = 0;
                for (j = 0; j < s; j++) acc += ROS_A[s][j] * I->ros_u[j][i];
                I->ros_y[i] = I->x[i] + acc;
            }
            if (evaluate_stage(I, t + ROS_ALPHA[s] * h, I->ros_y, I->zs, I->ros_f)) return 1;
            f = I->ros_f;
        }
        for (i = 0; i < nx; i++) {
            double acc = 0;
            for (j = 0; j < s; j++) acc += ROS_C[s][j] * I->ros_u[j][i];
            u[i] = f[i] + acc / h + ROS_GAMMA_S[s] * h * I->ros_ft[i];
        }
        lu_solve(I->lu, nx, I->piv, u);
    }
    for (i = 0; i < nx; i++) {
        double xn = I->x[i], e = 0, sc;
        for (s = 0; s < FM_ROS_NSTAGE; s++) {
            xn += ROS_M[s] * I->ros_u[s][i];
            e += ROS_E[s] * I->ros_u[s][i];
        }
        if (!isfinite(xn)) {
            snprintf(I->msg, sizeof I->msg, "%s is not finite after a Rosenbrock step at t = %g with h = %g",
                     xname(I, i, buf, sizeof buf), t, h);
            return 1;
        }
        I->x5[i] = xn;
        sc = atol_of(I, i) + I->s[FM_SOLVER_RTOL] * fmax(fabs(I->x[i]), fabs(xn));
        sum += (e / sc) * (e / sc);
    }
    *err = sqrt(sum / nx);
    return 0;
}

/* One trial step of a one-step stiff method (ros_step, xp_step): from (t, x = I->x) with
 * f(t, x) = I->k[0], J = I->jac, df/dt = I->ros_ft; result I->x5 and the scaled error norm. */
typedef int (*fm_trial)(fm_instance *I, double t, double h, double *err);

/* Integrate I->x, I->z from I->t to tend with the one-step stiff method `trial`
 * whose error estimate is of order `order` - 1 (same tolerances, step control and
 * failure handling as integrate_dp; J and df/dt once per accepted point, reused
 * by rejected trials; without a proposal the first step is first_step's, or the
 * whole interval if `whole`). Returns 1 with I->msg on failure. */
static int integrate_one_step(fm_instance *I, double tend, fm_trial trial, double order, int whole) {
    const fm_model *m = I->m;
    int nx = m->nx, steps = 0, fresh = 1;
    double t = I->t, h = I->h_next, err;

    memcpy(I->k[0], I->xdot, (size_t)nx * sizeof(double));   /* f(t, x): I is up to date */
    if (!(h > 0)) h = whole ? tend - t : first_step(I);
    while (t < tend) {
        double hmin = 16 * DBL_EPSILON * fmax(1.0, fabs(t)), fac, tn;
        int last = 0;
        if (out_of_steps(I, ++steps, tend, t, h)) return 1;
        if (t + h > tend - hmin) { h = tend - t; last = 1; }
        if (fresh) {   /* a new point: its Jacobian and time derivative */
            memcpy(I->zs, I->z, (size_t)m->nz * sizeof(double));
            if (jacobian(I, t, I->x, I->z)) return 1;
            if (!m->ode_uses_t) memset(I->ros_ft, 0, (size_t)nx * sizeof(double));   /* df/dt = 0 */
            else if (time_derivative(I, t, I->x, I->k[0])) return 1;
            fresh = 0;
        }
        memcpy(I->zs, I->z, (size_t)m->nz * sizeof(double));
        tn = last ? tend : t + h;
        /* a trial fails if a stage or f at the new point (the next stage 1) fails */
        if (trial(I, t, h, &err) ||
            (err <= 1 && evaluate_stage(I, tn, I->x5, I->zs, I->ros_f))) {
            if (retry_smaller(I, &h, hmin, t)) return 1;
            continue;
        }
        fac = err > 0 ? fmin(5.0, fmax(0.2, 0.9 * pow(err, -1.0 / order))) : 5.0;
        if (err <= 1) {                         /* accept */
            t = tn;
            accept_point(I);
            fresh = 1;
        } else {
            I->n_rejected++;
        }
        h *= fac;
        if (underflow(I, h, hmin, t, tend, err)) return 1;
    }
    I->t = tend;
    I->h_next = h;
    return 0;
}

/* ======================================================================== */
/* co-simulation: extrapolated linearly implicit Euler, for stiff models    */
/* ======================================================================== */

/* The linearly implicit Euler method with polynomial extrapolation (the
 * method of Deuflhard's LIMEX and of SEULEX; E. Hairer, G. Wanner, Solving
 * Ordinary Differential Equations II, 2nd ed., section IV.9). Over a macro
 * step H from (t, x), column j (j = 0, 1, ...) of the tableau takes n_j = j + 1
 * substeps of size h = H / n_j,
 *     (I - h J) d_i = h (f(t_i, y_i) + h df/dt),   y_{i+1} = y_i + d_i,
 * with J = df/dx (the generated Jacobian kernel) and df/dt computed once at
 * (t, x) and reused by every substep of every column (df/dt only where der(x)
 * depends on t). Each substep is L-stable (stiff components are damped, not
 * amplified). The columns' results T_j0 = y_{n_j} have error expansions in
 * powers of h; the Aitken-Neville recursion
 *     T_{j,k} = T_{j,k-1} + (T_{j,k-1} - T_{j-1,k-1}) / (n_j / n_{j-k} - 1)
 * eliminates them, T_jj is of order j + 1. Columns are added until the
 * scaled difference |T_jj - T_j,j-1| (the error estimate of T_j,j-1, the same
 * norm as the other methods, cs_rtol) is within tolerance; then T_jj is taken
 * (*cols = n_j). If FM_EX_COLS columns do not reach it, the step is rejected.
 * The next step size is H * 0.9 err^(-1/cols) (between H / 10 and 4 H; no
 * growth when nearly all columns were needed). */
static int ex_step(fm_instance *I, double t, double H, int *cols, double *err) {
    const fm_model *m = I->m;
    int nx = m->nx, j, k, i, sub, bad;
    size_t nn = (size_t)nx * (size_t)nx;
    char buf[32];
    *err = INFINITY;
    for (j = 0; j < FM_EX_COLS; j++) {
        int n = j + 1;
        double h = H / n, e = 0;
        double **cur = I->ex_row[j % 2], **prev = I->ex_row[(j + 1) % 2];
        for (i = 0; i < (int)nn; i++) I->lu[i] = -h * I->jac[i];
        for (i = 0; i < nx; i++) I->lu[i + (size_t)i * nx] += 1;
        if ((bad = lu_factor(I->lu, nx, I->piv)) != 0) {
            snprintf(I->msg, sizeof I->msg, "the extrapolation iteration matrix I - h J is singular (column %d) "
                     "at t = %g with h = %g", bad - 1, t, h);
            return 1;
        }
        memcpy(I->ex_y, I->x, (size_t)nx * sizeof(double));
        for (sub = 0; sub < n; sub++) {
            const double *f = I->k[0];
            if (sub > 0) {
                if (evaluate_stage(I, t + sub * h, I->ex_y, I->zs, I->ex_f)) return 1;
                f = I->ex_f;
            }
            for (i = 0; i < nx; i++) I->ex_d[i] = h * (f[i] + (m->ode_uses_t ? h * I->ros_ft[i] : 0.0));
            lu_solve(I->lu, nx, I->piv, I->ex_d);
            for (i = 0; i < nx; i++) I->ex_y[i] += I->ex_d[i];
        }
        memcpy(cur[0], I->ex_y, (size_t)nx * sizeof(double));
        for (k = 1; k <= j; k++) {
            double den = (double)n / (double)(n - k) - 1.0;
            for (i = 0; i < nx; i++) cur[k][i] = cur[k - 1][i] + (cur[k - 1][i] - prev[k - 1][i]) / den;
        }
        *cols = n;
        if (j == 0) continue;
        for (i = 0; i < nx; i++) {
            double d = cur[j][i] - cur[j - 1][i];
            double sc = atol_of(I, i) + I->s[FM_SOLVER_RTOL] * fmax(fabs(I->x[i]), fabs(cur[j][i]));
            if (!isfinite(cur[j][i])) {
                snprintf(I->msg, sizeof I->msg, "%s is not finite after an extrapolation step at t = %g "
                         "with h = %g", xname(I, i, buf, sizeof buf), t, H);
                return 1;
            }
            e += (d / sc) * (d / sc);
        }
        *err = sqrt(e / nx);
        if (*err <= 1) {
            memcpy(I->x5, cur[j], (size_t)nx * sizeof(double));
            return 0;
        }
    }
    return 0;
}

/* Integrate I->x, I->z from I->t to tend with the extrapolation method (J and
 * df/dt once per accepted point, reused by a rejected trial; the same failure
 * handling as integrate_one_step). Returns 1 with I->msg on failure. */
static int integrate_ex(fm_instance *I, double tend) {
    const fm_model *m = I->m;
    int nx = m->nx, steps = 0, fresh = 1, cols = 0;
    double t = I->t, H = I->h_next, err, fac;

    memcpy(I->k[0], I->xdot, (size_t)nx * sizeof(double));   /* f(t, x): I is up to date */
    if (!(H > 0)) H = tend - t;
    while (t < tend) {
        double hmin = 16 * DBL_EPSILON * fmax(1.0, fabs(t)), tn;
        int last = 0;
        if (out_of_steps(I, ++steps, tend, t, H)) return 1;
        if (t + H > tend - hmin) { H = tend - t; last = 1; }
        if (fresh) {
            memcpy(I->zs, I->z, (size_t)m->nz * sizeof(double));
            if (jacobian(I, t, I->x, I->z) || (m->ode_uses_t && time_derivative(I, t, I->x, I->k[0])))
                return 1;
            fresh = 0;
        }
        memcpy(I->zs, I->z, (size_t)m->nz * sizeof(double));
        tn = last ? tend : t + H;
        if (ex_step(I, t, H, &cols, &err) ||
            (err <= 1 && evaluate_stage(I, tn, I->x5, I->zs, I->ros_f))) {
            if (retry_smaller(I, &H, hmin, t)) return 1;
            continue;
        }
        fac = err > 0 ? fmin(4.0, fmax(0.1, 0.9 * pow(err, -1.0 / cols))) : 4.0;
        if (err <= 1) {                         /* accept */
            t = tn;
            accept_point(I);
            fresh = 1;
            H *= cols < FM_EX_COLS - 1 ? fac : fmin(fac, 1.0);
        } else {
            I->n_rejected++;
            H *= fmin(fac, 0.5);
        }
        if (underflow(I, H, hmin, t, tend, err)) return 1;
    }
    I->t = tend;
    I->h_next = H;
    return 0;
}

/* ======================================================================== */
/* co-simulation: an exponential Rosenbrock method, for stiff models        */
/* ======================================================================== */

/* exprb43 of M. Hochbruck, A. Ostermann, J. Schweitzer, "Exponential
 * Rosenbrock-type methods", SIAM J. Numer. Anal. 47(1), 786-803 (2009): order
 * 4 with an embedded method of order 3, three evaluations of der(x) and one
 * Jacobian per step. With J = df/dx at the step's start (t, x) (the generated
 * Jacobian kernel), g(y) = f(y) - J y and phi_k the entire functions
 * phi_0(Z) = exp(Z), phi_{k+1}(Z) = (phi_k(Z) - I / k!) / Z,
 *     U2 = x + (h/2) phi_1(h J / 2) f(x),         D2 = g(U2) - g(x),
 *     U3 = x + h phi_1(h J) (f(x) + D2),           D3 = g(U3) - g(x),
 *     x_new = x + h phi_1(h J) f(x) + h phi_3(h J) (16 D2 - 2 D3) + h phi_4(h J) (-48 D2 + 12 D3),
 * and the error estimate (x_new minus an embedded solution of order 3) h phi_1(h J) (D3 - 4 D2):
 * the published embedded method (b2 = 16 phi_3, b3 = -2 phi_3) gives 12 h phi_4(h J) (D3 - 4 D2);
 * any b2 - 4 d, b3 + d keeps the order-3 condition b2 / 8 + b3 / 2 = phi_3, and d = phi_1 makes
 * the estimate the first column of the block that gives x_new (no fourth product; within
 * 0.6-1.7x of the published estimate over the FingerDynamics benchmark).
 * The linear part of the model is integrated exactly: a model that is linear
 * with constant inputs over the step is solved to rounding in one step, and
 * the step size is limited by the nonlinearity only, not by the stiffness.
 * Models whose der(x) depends on t carry t as one more state (t' = 1, the
 * Jacobian's last column df/dt by a forward difference). The products
 * sum_k phi_k(A) b_k are the last column of the upper right block of exp of
 * the augmented matrix [[A, B], [0, K]] (B = [b_p .. b_1], K the p x p shift;
 * A. H. Al-Mohy, N. J. Higham, SIAM J. Sci. Comput. 33(2), 488-511, 2011),
 * computed by scaling and squaring: phi_k(A / 2^s) (|A / 2^s|_1 <= 1/2) by a
 * Taylor polynomial, exp(A / 2^(s-j)) (j = 0..s) once per step and shared by
 * every product; each product then squares its n x p block only. */

#define FM_XP_THETA 1.0   /* |A / 2^s|_1 bound of the Taylor polynomial */
#define FM_XP_TAYLOR 15   /* its degree: phi_4's truncation below 1e-16 relative at FM_XP_THETA */

/* c = a b, n x n column major (c distinct from a and b); two columns of c per pass
 * over a (each element of a loaded once for both). */
static void mat_mul(const double *restrict a, const double *restrict b, double *restrict c, int n) {
    int i, j, k;
    for (j = 0; j + 1 < n; j += 2) {
        double *restrict c0 = c + (size_t)j * n, *restrict c1 = c0 + n;
        for (i = 0; i < n; i++) c0[i] = c1[i] = 0;
        for (k = 0; k < n; k++) {
            const double *restrict ak = a + (size_t)k * n;
            double b0 = b[k + (size_t)j * n], b1 = b[k + (size_t)(j + 1) * n];
            for (i = 0; i < n; i++) {
                double av = ak[i];
                c0[i] += av * b0;
                c1[i] += av * b1;
            }
        }
    }
    if (j < n) {
        double *restrict cj = c + (size_t)j * n;
        for (i = 0; i < n; i++) cj[i] = 0;
        for (k = 0; k < n; k++) {
            const double *restrict ak = a + (size_t)k * n;
            double bkj = b[k + (size_t)j * n];
            for (i = 0; i < n; i++) cj[i] += ak[i] * bkj;
        }
    }
}

/* y = a x (a n x n column major), or y += a x if acc. */
static void mat_vec(const double *restrict a, const double *restrict x, double *restrict y, int n, int acc) {
    int i, k;
    if (!acc) for (i = 0; i < n; i++) y[i] = 0;
    for (k = 0; k < n; k++) {
        const double *restrict ak = a + (size_t)k * n;
        double xk = x[k];
        if (xk == 0) continue;
        for (i = 0; i < n; i++) y[i] += ak[i] * xk;
    }
}

/* Balance A = I->xp_a in place, A <- D^-1 A D with D = diag(I->xp_d) powers of 2
 * (exact; Osborne's iteration as in LAPACK's dgebal, without permutations):
 * row and column norms of each index brought within a factor 2, which lowers
 * |A|_1 and so the number of squarings. phi_k(A) = D phi_k(D^-1 A D) D^-1. */
static void xp_balance(fm_instance *I, int n) {
    double *a = I->xp_a, *d = I->xp_d;
    int i, j, sweep, done = 0;
    for (i = 0; i < n; i++) d[i] = 1;
    for (sweep = 0; sweep < 8 && !done; sweep++) {
        done = 1;
        for (i = 0; i < n; i++) {
            double c = 0, r = 0, f = 1, sum;
            for (j = 0; j < n; j++) {
                if (j == i) continue;
                c += fabs(a[j + (size_t)i * n]);
                r += fabs(a[i + (size_t)j * n]);
            }
            if (c == 0 || r == 0) continue;
            sum = c + r;
            /* scaling column i by f and row i by 1 / f: c -> c f, r -> r / f */
            while (c < r / 2 && f < 0x1p60) { f *= 2; c *= 2; r /= 2; }
            while (c / 2 >= r && f > 0x1p-60) { f /= 2; c /= 2; r *= 2; }
            if (c + r < 0.95 * sum) {
                done = 0;
                d[i] *= f;
                for (j = 0; j < n; j++) a[j + (size_t)i * n] *= f;
                for (j = 0; j < n; j++) a[i + (size_t)j * n] /= f;
            }
        }
    }
}

/* From A = I->xp_a (n x n, balanced): s, phi_k(A / 2^s) for k = 1..FM_XP_P and the
 * exponentials exp(A / 2^(s-j)), j = 0..s. Returns 1 (I->msg set) if A is not
 * finite or too large for FM_XP_LEVELS squarings (the step is then retried smaller). */
static int xp_prepare(fm_instance *I, int n, double t, double h) {
    enum { Q = FM_XP_TAYLOR, P = FM_XP_P };
    double norm = 0, scale, fact[Q + P + 1];
    double *a = I->xp_a, *a2 = I->xp_t, *a3 = I->xp_e[1], *a4 = I->xp_e[2], *acc = I->xp_phi[1];
    double *phi4 = I->xp_phi[P];
    size_t nn = (size_t)n * (size_t)n, e;
    int i, j, k, s = 0;
    for (j = 0; j < n; j++) {
        double col = 0;
        for (i = 0; i < n; i++) col += fabs(a[i + (size_t)j * n]);
        norm = fmax(norm, col);
    }
    if (!isfinite(norm)) {
        snprintf(I->msg, sizeof I->msg, "the Jacobian times the step is not finite at t = %g (h = %g)", t, h);
        return 1;
    }
    while ((norm > FM_XP_THETA * ldexp(1.0, s) || s < 1) && s < FM_XP_LEVELS) s++;
    if (norm > FM_XP_THETA * ldexp(1.0, s)) {
        snprintf(I->msg, sizeof I->msg, "|h J|_1 = %g is too large for the exponential method at t = %g "
                 "(h = %g)", norm, t, h);
        return 1;
    }
    I->xp_s = s;
    scale = ldexp(1.0, -s);
    for (e = 0; e < nn; e++) a[e] *= scale;   /* A / 2^s from here on */
    fact[0] = 1;
    for (k = 1; k <= Q + P; k++) fact[k] = fact[k - 1] * k;
    /* phi_4 = sum_{i=0}^{Q} A^i / (i + 4)!, Q = 15, by Paterson-Stockmeyer in A^4:
     * C_m = sum_{i=0}^{3} A^i / (4m + i + 4)!, phi_4 = C_0 + A^4 (C_1 + A^4 (C_2 + A^4 C_3)) */
    mat_mul(a, a, a2, n);
    mat_mul(a2, a, a3, n);
    mat_mul(a2, a2, a4, n);
    for (k = 3; k >= 0; k--) {
        const double c0 = 1 / fact[4 * k + P], c1 = 1 / fact[4 * k + 1 + P],
                     c2 = 1 / fact[4 * k + 2 + P], c3 = 1 / fact[4 * k + 3 + P];
        if (k < 3) mat_mul(a4, phi4, acc, n);
        for (e = 0; e < nn; e++)
            acc[e] = (k < 3 ? acc[e] : 0) + c1 * a[e] + c2 * a2[e] + c3 * a3[e];
        for (i = 0; i < n; i++) acc[i + (size_t)i * n] += c0;
        memcpy(phi4, acc, nn * sizeof(double));
    }
    /* phi_k = A phi_{k+1} + I / k!, down to phi_0 = exp(A / 2^s) = I->xp_e[0] */
    for (k = P - 1; k >= 0; k--) {
        double *dst = k > 0 ? I->xp_phi[k] : I->xp_e[0];
        mat_mul(a, I->xp_phi[k + 1], dst, n);
        for (i = 0; i < n; i++) dst[i + (size_t)i * n] += 1 / fact[k];
    }
    for (j = 0; j < s; j++) mat_mul(I->xp_e[j], I->xp_e[j], I->xp_e[j + 1], n);
    return 0;
}

/* w = sum_{k=1}^{p} phi_k(A / 2^(s-L)) b_k, b_k = b[(k-1) n ..], A / 2^s as
 * prepared (L <= s squarings of the augmented block; L = s: phi_k(A)), through
 * the balanced matrix: D phi_k(D^-1 A D / 2^(s-L)) D^-1 b_k; and, if w0 is not
 * NULL, w0 = phi_1(A / 2^(s-L)) b_p (the block's first column). */
static void xp_apply(fm_instance *I, int n, const double *b, int p, int L, double *w, double *w0) {
    double *x = I->xp_x, *y = I->xp_y, inv[FM_XP_P], bscale = ldexp(1.0, -L), tau;
    int c, j, r, lev;
    inv[0] = 1;
    for (j = 1; j < p; j++) inv[j] = inv[j - 1] / j;
    /* X0[:, c] = sum_{j<=c} 2^(-L j) phi_{j+1}(A / 2^s) B[:, c-j] / 2^L, B[:, c] = b_{p-c} */
    for (c = 0; c < p; c++) {
        double *xc = x + (size_t)c * n, sj = bscale;
        for (r = 0; r < n; r++) xc[r] = 0;
        for (j = 0; j <= c; j++, sj *= bscale) {
            const double *bc = b + (size_t)(p - 1 - (c - j)) * n;
            for (r = 0; r < n; r++) y[r] = sj * bc[r] / I->xp_d[r];   /* D^-1 b: balanced coordinates */
            mat_vec(I->xp_phi[j + 1], y, xc, n, 1);
        }
    }
    /* squarings: X <- exp(A / 2^(s-lev)) X + X N(tau), N(tau)[r][c] = tau^(c-r) / (c-r)! */
    for (lev = 0, tau = bscale; lev < L; lev++, tau *= 2) {
        for (c = 0; c < p; c++) {
            double *yc = y + (size_t)c * n, tp = 1;
            mat_vec(I->xp_e[lev], x + (size_t)c * n, yc, n, 0);
            for (j = 0; j <= c; j++, tp *= tau) {   /* r = c - j */
                const double *xr = x + (size_t)(c - j) * n;
                double f = tp * inv[j];
                for (r = 0; r < n; r++) yc[r] += f * xr[r];
            }
        }
        memcpy(x, y, (size_t)n * p * sizeof(double));
    }
    for (r = 0; r < n; r++) w[r] = I->xp_d[r] * x[(size_t)(p - 1) * n + r];
    if (w0) for (r = 0; r < n; r++) w0[r] = I->xp_d[r] * x[r];   /* first column: phi_1 b_p */
}

/* d = f(t + c h, u) - f(t, x) - J~ (u~ - x~) for a stage point u (nx) at t + c h; in the
 * t-augmented form (n = nx + 1) the time component of d is 0. fu = f(t + c h, u). */
static void xp_defect(fm_instance *I, int n, const double *u, const double *fu, double ch, double *d) {
    int nx = I->m->nx, i;
    for (i = 0; i < nx; i++) I->xp_u[i] = u[i] - I->x[i];
    if (n > nx) I->xp_u[nx] = ch;
    for (i = 0; i < nx; i++) d[i] = fu[i] - I->k[0][i];
    if (n > nx) d[nx] = 0;
    /* J~ (u - x) with J~ the unscaled Jacobian (+ df/dt column) */
    for (i = 0; i < nx; i++) {
        int j;
        double acc = 0;
        for (j = 0; j < nx; j++) acc += I->jac[i + (size_t)j * nx] * I->xp_u[j];
        if (n > nx) acc += I->ros_ft[i] * ch;
        d[i] -= acc;
    }
}

/* One trial exprb43 step of size h from (t, x = I->x), f(t, x) = I->k[0], J = I->jac,
 * df/dt = I->ros_ft; stage z's warm-started in I->zs. Result: I->x5 and the scaled
 * error norm *err. Returns 1 (I->msg set) on failure. */
static int xp_step(fm_instance *I, double t, double h, double *err) {
    const fm_model *m = I->m;
    int nx = m->nx, n = nx + (m->ode_uses_t ? 1 : 0), i, j, s;
    double *b = I->xp_b, sum = 0;
    char buf[32];

    /* A = h J~: h J, and for t carried as a state a last column h df/dt and a zero last row */
    memset(I->xp_a, 0, (size_t)n * (size_t)n * sizeof(double));
    for (j = 0; j < nx; j++)
        for (i = 0; i < nx; i++) I->xp_a[i + (size_t)j * n] = h * I->jac[i + (size_t)j * nx];
    if (n > nx) for (i = 0; i < nx; i++) I->xp_a[i + (size_t)nx * n] = h * I->ros_ft[i];
    xp_balance(I, n);
    if (xp_prepare(I, n, t, h)) return 1;
    s = I->xp_s;
    for (i = 0; i < nx; i++) I->xp_f[i] = I->k[0][i];
    if (n > nx) I->xp_f[nx] = 1;
    /* U2 = x + phi_1(h J / 2) (h / 2) f */
    for (i = 0; i < n; i++) b[i] = 0.5 * h * I->xp_f[i];
    xp_apply(I, n, b, 1, s - 1, I->xp_w, NULL);
    for (i = 0; i < nx; i++) I->xs[i] = I->x[i] + I->xp_w[i];
    if (evaluate_stage(I, t + 0.5 * h, I->xs, I->zs, I->ros_f)) return 1;
    xp_defect(I, n, I->xs, I->ros_f, 0.5 * h, I->xp_d2);
    /* U3 = x + phi_1(h J) h (f + D2) */
    for (i = 0; i < n; i++) b[i] = h * (I->xp_f[i] + I->xp_d2[i]);
    xp_apply(I, n, b, 1, s, I->xp_w, NULL);
    for (i = 0; i < nx; i++) I->xs[i] = I->x[i] + I->xp_w[i];
    if (evaluate_stage(I, t + h, I->xs, I->zs, I->ros_f)) return 1;
    xp_defect(I, n, I->xs, I->ros_f, h, I->xp_d3);
    /* x_new = x + phi_1 h f + phi_3 h (16 D2 - 2 D3) + phi_4 h (-48 D2 + 12 D3) */
    for (i = 0; i < n; i++) {
        b[i] = h * I->xp_f[i];
        b[n + i] = 0;
        b[2 * n + i] = h * (16 * I->xp_d2[i] - 2 * I->xp_d3[i]);
        b[3 * n + i] = h * (-48 * I->xp_d2[i] + 12 * I->xp_d3[i]);
    }
    /* ... and the error estimate phi_1(h J) h (D3 - 4 D2) = phi_1(h J) b_4 / 12, the block's
     * first column (I->xp_d2 reused) */
    xp_apply(I, n, b, 4, s, I->xp_w, I->xp_d2);
    for (i = 0; i < nx; i++) {
        I->x5[i] = I->x[i] + I->xp_w[i];
        I->xp_d2[i] /= 12;
    }
    for (i = 0; i < nx; i++) {
        double sc = atol_of(I, i) + I->s[FM_SOLVER_RTOL] * fmax(fabs(I->x[i]), fabs(I->x5[i]));
        if (!isfinite(I->x5[i])) {
            snprintf(I->msg, sizeof I->msg, "%s is not finite after an exponential step at t = %g with h = %g",
                     xname(I, i, buf, sizeof buf), t, h);
            return 1;
        }
        sum += (I->xp_d2[i] / sc) * (I->xp_d2[i] / sc);
    }
    *err = sqrt(sum / nx);
    return 0;
}

/* exprb43 for a model with a constant Jacobian whose der(x) does not depend on t: with
 * f(x) = J x + c over the step (inputs held), D2 = D3 = 0 and the method is the exact
 * solution x + h phi_1(h J) f(x) of the whole interval in one step. phi_1(h J) is computed
 * (columns phi_1(h J) e_j, scaling and squaring as in xp_step) when h or the parameters
 * changed, else reused (h counts as unchanged within the rounding of tend - t, the
 * rounding the time grid itself has). Returns 1 with I->msg on failure; -1 if h J is too large for
 * the squarings (the caller then takes the general steps). */
static int integrate_xp_linear(fm_instance *I, double tend) {
    const fm_model *m = I->m;
    int nx = m->nx, i, j;
    double h = tend - I->t;
    char buf[32];
    if (!I->xp_cached || fabs(I->xp_h - h) > 4 * DBL_EPSILON * fmax(fabs(tend), fabs(I->t)) ||
        memcmp(I->xp_p, I->p, (size_t)m->np * sizeof(double))) {
        if (jacobian(I, I->t, I->x, I->z)) return 1;
        for (i = 0; i < nx * nx; i++) I->xp_a[i] = h * I->jac[i];
        xp_balance(I, nx);
        if (xp_prepare(I, nx, I->t, h)) return -1;
        for (j = 0; j < nx; j++) {
            memset(I->xp_b, 0, (size_t)nx * sizeof(double));
            I->xp_b[j] = 1;
            xp_apply(I, nx, I->xp_b, 1, I->xp_s, I->xp_phi1 + (size_t)j * nx, NULL);
        }
        I->xp_h = h;
        memcpy(I->xp_p, I->p, (size_t)m->np * sizeof(double));
        I->xp_cached = 1;
    }
    for (i = 0; i < nx; i++) I->xp_w[i] = I->xp_h * I->xdot[i];   /* f(t, x): I is up to date */
    mat_vec(I->xp_phi1, I->xp_w, I->x5, nx, 0);
    for (i = 0; i < nx; i++) {
        I->x5[i] += I->x[i];
        if (!isfinite(I->x5[i])) {
            snprintf(I->msg, sizeof I->msg, "%s is not finite after an exponential step at t = %g with h = %g",
                     xname(I, i, buf, sizeof buf), I->t, h);
            return 1;
        }
    }
    memcpy(I->x, I->x5, (size_t)nx * sizeof(double));
    I->n_accepted++;
    I->t = tend;
    return 0;
}

/* Integrate I->x, I->z from I->t to tend with the method cs_method selects;
 * exactly in one step where der(x) depends on none of t, x, z (fm_model.ode_const:
 * it is constant over the step, I->xdot is its value). */
static int integrate(fm_instance *I, double tend) {
    if (I->m->ode_const) {
        int i;
        for (i = 0; i < I->m->nx; i++) I->x[i] += (tend - I->t) * I->xdot[i];
        I->t = tend;
        return 0;
    }
    if (I->s[FM_SOLVER_METHOD] == 3) {                                                    /* exprb43 */
        if (I->m->jac_const && !I->m->ode_uses_t) {
            int r = integrate_xp_linear(I, tend);
            if (r >= 0) return r;
        }
        return integrate_one_step(I, tend, xp_step, 4, 1);
    }
    if (I->s[FM_SOLVER_METHOD] == 2) return integrate_ex(I, tend);
    if (I->s[FM_SOLVER_METHOD] == 1) return integrate_one_step(I, tend, ros_step, 3, 0);  /* RODAS3 */
    return integrate_dp(I, tend);
}

/* ======================================================================== */
/* co-simulation: sample instants of the discrete-time states               */
/* ======================================================================== */

/* Two times closer than this are the same instant (sample instants against
 * communication points). */
static double time_tol(double t) { return 1e-9 * (1 + fabs(t)); }

/* t_k = t_start + k * sample_period, computed from k (no accumulated sums). */
static double sample_time(const fm_instance *I, long long k) {
    return I->t_start + (double)k * I->m->sample_period;
}

/* Perform every sample instant t_k in [I->t, tend) -- the start included,
 * tend excluded, both with the tolerance time_tol -- in order; I is up to
 * date at I->t on entry and at the last instant on return. At each t_k: the
 * continuous states are integrated to t_k (nothing to do if t_k is I->t),
 * z, xdot, y are brought up to date there with the held inputs, then
 * xd = update(t, x, u, p, z, xd), and the model is evaluated again with
 * the new xd (the integration continues from a consistent point).
 * Returns 1 with I->msg set on failure. */
static int sample_until(fm_instance *I, double tend) {
    const fm_model *m = I->m;
    const double *args[6];
    int i;
    for (;;) {
        double tk = sample_time(I, I->k_sample);
        if (!(tk < tend - time_tol(tend))) return 0;
        if (tk > I->t + time_tol(I->t)) {
            if (m->nx > 0) {
                if (integrate(I, tk)) return 1;
            } else {
                I->t = tk;
            }
            I->dirty = 1;
            if (update_quiet(I)) return 1;
        }
        base_args(I, args, &I->t, I->x, I->p, I->z);
        if (call(I, &m->update, args, 6, &I->xdn, 1)) {
            snprintf(I->msg, sizeof I->msg, "the discrete-state update could not be evaluated at sample "
                     "instant %lld (t = %g)", I->k_sample, I->t);
            return 1;
        }
        for (i = 0; i < m->nd; i++) {
            if (!isfinite(I->xdn[i])) {
                snprintf(I->msg, sizeof I->msg, "the update of %s = %g at sample instant %lld (t = %g) is "
                         "not finite", I->vxd[i] ? I->vxd[i]->name : "?", I->xdn[i], I->k_sample, I->t);
                return 1;
            }
        }
        memcpy(I->xd, I->xdn, (size_t)m->nd * sizeof(double));
        I->k_sample++;
        I->dirty = 1;
        if (update_quiet(I)) return 1;
    }
}

/* Bring what the integrator needs at the start of a step up to date. A model
 * with discrete states needs everything (its first sample uses z and y).
 * Otherwise the outputs at the start are not needed (they are evaluated at
 * the end of the step): only xdot, after the Newton solve (and the
 * assertions) if xdot depends on z; nothing without continuous states. The
 * instance stays dirty: the end of the step evaluates everything. */
static int step_start(fm_instance *I) {
    const fm_model *m = I->m;
    if (!I->dirty || m->nd > 0) return update_quiet(I);
    if (m->nx == 0) return 0;
    if (m->ode_uses_z) return evaluate_at(I, I->t, I->x, I->z, I->xdot, NULL, 0);
    return evaluate_stage(I, I->t, I->x, I->z, I->xdot);
}

fm_status fm_do_step(fm_instance *I, const char *func, double tc, double h) {
    const fm_model *m = I->m;
    double t0 = I->t, h0 = I->h_next;
    long long k0 = I->k_sample;
    int dirty0 = I->dirty, fail;
    fm_status st;

    if (!isfinite(h) || !(h > 0)) {
        fm_log(I, FM_ERROR, "%s: communicationStepSize = %g must be > 0", func, h);
        return FM_ERROR;
    }
    if (!isfinite(tc) || fabs(tc - I->t) > 1e-9 * (1 + fabs(I->t))) {
        fm_log(I, FM_ERROR, "%s: currentCommunicationPoint = %.17g does not match the FMU's time %.17g",
               func, tc, I->t);
        return FM_ERROR;
    }
    if (I->stop_defined && t0 + h > I->t_stop + time_tol(I->t_stop)) {
        fm_log(I, FM_ERROR, "%s: the step from t = %.17g to %.17g ends after the stopTime %.17g given "
               "at initialization", func, t0, t0 + h, I->t_stop);
        return FM_ERROR;
    }
    if (m->nd > 0) {
        /* sample instants in [t, t + h): bounded work per doStep */
        double n_samples = floor((t0 + h - I->t_start) / m->sample_period) - (double)I->k_sample + 1;
        if (!(n_samples <= FM_MAX_SAMPLES)) {
            fm_log(I, FM_ERROR, "%s: communicationStepSize = %g spans %.3g sample instants (sample period "
                   "%g s); one step may perform at most %d", func, h, n_samples, m->sample_period,
                   FM_MAX_SAMPLES);
            return FM_ERROR;
        }
    }
    memcpy(I->x0, I->x, (size_t)m->nx * sizeof(double));
    memcpy(I->z0, I->z, (size_t)m->nz * sizeof(double));
    memcpy(I->xdot0, I->xdot, (size_t)m->nx * sizeof(double));
    memcpy(I->y0, I->y, (size_t)m->ny * sizeof(double));
    memcpy(I->xd0, I->xd, (size_t)m->nd * sizeof(double));
    I->n_accepted = I->n_rejected = I->n_jac = 0;

    /* inputs are held constant over the step; integration starts from a
     * consistent point (t, x, z, xdot); the sample instants in [t, t + h)
     * split it (sample_until); outputs are evaluated at t + h */
    fail = step_start(I);
    if (!fail && m->nd > 0) fail = sample_until(I, t0 + h);
    if (!fail && m->nx > 0) fail = integrate(I, t0 + h);
    if (!fail && !all_finite(I->x, m->nx)) {
        snprintf(I->msg, sizeof I->msg, "the states are not finite at the end of the step");
        fail = 1;
    }
    if (!fail) {
        I->t = t0 + h;
        I->dirty = 1;
        fail = update_quiet(I);
    }
    if (fail) {
        fm_log(I, FM_DISCARD, "%s: %s; step from t = %g to %g discarded, the FMU is back at t = %g",
               func, I->msg, t0, t0 + h, t0);
        I->t = t0;
        I->h_next = h0;
        I->dirty = dirty0;
        memcpy(I->x, I->x0, (size_t)m->nx * sizeof(double));
        memcpy(I->z, I->z0, (size_t)m->nz * sizeof(double));
        memcpy(I->xdot, I->xdot0, (size_t)m->nx * sizeof(double));
        memcpy(I->y, I->y0, (size_t)m->ny * sizeof(double));
        memcpy(I->xd, I->xd0, (size_t)m->nd * sizeof(double));
        I->k_sample = k0;
        I->last_ok_time = t0;
        I->last_step_status = FM_DISCARD;
        if (!dirty0) set_anchor(I);   /* z0 solved at (t0, x0) */
        return FM_DISCARD;
    }
    I->last_ok_time = I->t;
    if (m->nx > 0 && fm_logging_calls(I))
        fm_log_call(I, "%s: %s, %ld internal steps accepted, %ld rejected, %ld Jacobians", func,
                    I->s[FM_SOLVER_METHOD] == 3 ? "exponential Rosenbrock exprb43" :
                    I->s[FM_SOLVER_METHOD] == 2 ? "extrapolated linearly implicit Euler" :
                    I->s[FM_SOLVER_METHOD] == 1 ? "RODAS3" : "Dormand-Prince 5(4)",
                    I->n_accepted, I->n_rejected, I->n_jac);
    st = check_bounds(I, func);
    I->last_step_status = st;
    return st;
}

/* ======================================================================== */
/* directional and adjoint derivatives                                      */
/* ======================================================================== */

static int is_known(const fm_variable *v) {
    return v->kind == FM_STATE || v->kind == FM_INPUT || v->kind == FM_PARAMETER;
}

static int check_refs(fm_instance *I, const char *func, const unsigned int unknowns[], size_t nu,
                      const unsigned int knowns[], size_t nk) {
    size_t i;
    for (i = 0; i < nk; i++) {
        const fm_variable *v = lookup(I, func, knowns[i]);
        if (!v) return 0;
        if (!is_known(v)) {
            fm_log(I, FM_ERROR, "%s: known %s (value reference %u) must be a state, an input or a parameter",
                   func, v->name, v->vr);
            return 0;
        }
    }
    for (i = 0; i < nu; i++) {
        const fm_variable *v = lookup(I, func, unknowns[i]);
        if (!v) return 0;
        if (!is_known(v) && v->kind != FM_DERIVATIVE && v->kind != FM_OUTPUT && v->kind != FM_DISCRETE) {
            fm_log(I, FM_ERROR, "%s: unknown %s (value reference %u) must be a derivative, an output, "
                   "a discrete state, a state, an input or a parameter", func, v->name, v->vr);
            return 0;
        }
    }
    return 1;
}

/* The element of (a_x, a_u, a_p) or (a_xdot, a_y) that belongs to variable v;
 * NULL for a discrete state (held between samples: its derivative with
 * respect to every known is 0). */
static double *slot(const fm_variable *v, double *ax, double *au, double *ap, double *axdot, double *ay) {
    switch (v->kind) {
    case FM_STATE:      return &ax[v->index];
    case FM_INPUT:      return &au[v->index];
    case FM_PARAMETER:  return &ap[v->index];
    case FM_DERIVATIVE: return &axdot[v->index];
    case FM_OUTPUT:     return &ay[v->index];
    default:            return NULL;
    }
}

static fm_status derivative_prepare(fm_instance *I, const char *func, const fm_kernel *k, const char *what,
                                    const unsigned int unknowns[], size_t nu,
                                    const unsigned int knowns[], size_t nk) {
    fm_status st;
    if (!k->eval) {
        fm_log(I, FM_ERROR, "%s: this model provides no %s derivatives", func, what);
        return FM_ERROR;
    }
    if (!check_refs(I, func, unknowns, nu, knowns, nk)) return FM_ERROR;
    st = fm_refresh(I, func);
    return st > FM_WARNING ? FM_ERROR : st;
}

fm_status fm_directional_derivative(fm_instance *I, const char *func,
                                    const unsigned int unknowns[], size_t n_unknowns,
                                    const unsigned int knowns[], size_t n_knowns,
                                    const double seed[], double sensitivity[]) {
    const fm_model *m = I->m;
    const double *args[9];
    double *res[2];
    fm_status st = derivative_prepare(I, func, &m->fwd, "directional", unknowns, n_unknowns, knowns, n_knowns);
    size_t i;
    if (st > FM_WARNING) return st;
    memset(I->dx, 0, (size_t)m->nx * sizeof(double));
    memset(I->du, 0, (size_t)m->nu * sizeof(double));
    memset(I->dp, 0, (size_t)m->np * sizeof(double));
    for (i = 0; i < n_knowns; i++)
        *slot(find_var(m, knowns[i]), I->dx, I->du, I->dp, NULL, NULL) += seed[i];
    base_args(I, args, &I->t, I->x, I->p, I->z);
    args[6] = I->dx; args[7] = I->du; args[8] = I->dp;
    res[0] = I->dxdot; res[1] = I->dy;
    if (call(I, &m->fwd, args, 9, res, 2)) {
        fm_log(I, FM_ERROR, "%s: the directional derivative could not be evaluated at t = %g", func, I->t);
        return FM_ERROR;
    }
    for (i = 0; i < n_unknowns; i++) {
        const fm_variable *v = find_var(m, unknowns[i]);
        const double *d = slot(v, I->dx, I->du, I->dp, I->dxdot, I->dy);
        sensitivity[i] = d ? *d : 0.0;
        if (!isfinite(sensitivity[i])) {
            fm_log(I, FM_ERROR, "%s: the derivative of %s is not finite at t = %g", func, v->name, I->t);
            return FM_ERROR;
        }
    }
    return st;
}

fm_status fm_adjoint_derivative(fm_instance *I, const char *func,
                                const unsigned int unknowns[], size_t n_unknowns,
                                const unsigned int knowns[], size_t n_knowns,
                                const double seed[], double sensitivity[]) {
    const fm_model *m = I->m;
    const double *args[8];
    double *res[3];
    fm_status st = derivative_prepare(I, func, &m->adj, "adjoint", unknowns, n_unknowns, knowns, n_knowns);
    size_t i;
    if (st > FM_WARNING) return st;
    /* seeds on the unknowns; dxdot/dy hold the adjoint seeds bxdot/by, and
     * unknowns that are themselves knowns contribute directly (identity) */
    memset(I->dxdot, 0, (size_t)m->nx * sizeof(double));
    memset(I->dy, 0, (size_t)m->ny * sizeof(double));
    memset(I->dx, 0, (size_t)m->nx * sizeof(double));
    memset(I->du, 0, (size_t)m->nu * sizeof(double));
    memset(I->dp, 0, (size_t)m->np * sizeof(double));
    for (i = 0; i < n_unknowns; i++) {
        double *b = slot(find_var(m, unknowns[i]), I->dx, I->du, I->dp, I->dxdot, I->dy);
        if (b) *b += seed[i];
    }
    base_args(I, args, &I->t, I->x, I->p, I->z);
    args[6] = I->dxdot; args[7] = I->dy;
    res[0] = I->bx; res[1] = I->bu; res[2] = I->bp;
    if (call(I, &m->adj, args, 8, res, 3)) {
        fm_log(I, FM_ERROR, "%s: the adjoint derivative could not be evaluated at t = %g", func, I->t);
        return FM_ERROR;
    }
    for (i = 0; i < n_knowns; i++) {
        const fm_variable *v = find_var(m, knowns[i]);
        sensitivity[i] = *slot(v, I->bx, I->bu, I->bp, NULL, NULL) + *slot(v, I->dx, I->du, I->dp, NULL, NULL);
        if (!isfinite(sensitivity[i])) {
            fm_log(I, FM_ERROR, "%s: the adjoint sensitivity of %s is not finite at t = %g", func, v->name, I->t);
            return FM_ERROR;
        }
    }
    return st;
}

/* ======================================================================== */
/* FMU state                                                                */
/* ======================================================================== */

static size_t state_doubles(const fm_model *m) {
    return 1 + 2u * m->nx + m->nu + m->np + m->nz + m->ny + 2u * FM_SOLVER_COUNT + 5
         + m->nd + 2;   /* xd, t_start, k_sample */
}

static void move_d(double *b, size_t *k, double *v, int n, int save) {
    if (save) memcpy(b + *k, v, (size_t)n * sizeof(double));
    else memcpy(v, b + *k, (size_t)n * sizeof(double));
    *k += (size_t)n;
}

static void move_ll(double *b, size_t *k, long long *v, int save) {   /* exact below 2^53 */
    if (save) b[*k] = (double)*v; else *v = (long long)b[*k];
    (*k)++;
}

static void move_i(double *b, size_t *k, int *v, int n, int save) {
    int i;
    for (i = 0; i < n; i++, (*k)++) {
        if (save) b[*k] = (double)v[i]; else v[i] = (int)b[*k];
    }
}

/* Copy the numeric state of I into b (save = 1) or back (save = 0). */
static void transfer(fm_instance *I, double *b, int save) {
    const fm_model *m = I->m;
    size_t k = 0;
    move_d(b, &k, &I->t, 1, save);
    move_d(b, &k, I->x, m->nx, save);
    move_d(b, &k, I->u, m->nu, save);
    move_d(b, &k, I->p, m->np, save);
    move_d(b, &k, I->z, m->nz, save);
    move_d(b, &k, I->xdot, m->nx, save);
    move_d(b, &k, I->y, m->ny, save);
    move_d(b, &k, I->s, FM_SOLVER_COUNT, save);
    move_d(b, &k, &I->h_next, 1, save);
    move_d(b, &k, &I->last_ok_time, 1, save);
    move_i(b, &k, &I->state, 1, save);
    move_i(b, &k, &I->dirty, 1, save);
    move_i(b, &k, &I->last_step_status, 1, save);
    move_i(b, &k, I->solver_set, FM_SOLVER_COUNT, save);
    move_d(b, &k, I->xd, m->nd, save);
    move_d(b, &k, &I->t_start, 1, save);
    move_ll(b, &k, &I->k_sample, save);
}

static const fm_fmu_state *valid_state(fm_instance *I, const char *func, const void *state) {
    const fm_fmu_state *S = (const fm_fmu_state *)state;
    if (!S) {
        fm_log(I, FM_ERROR, "%s: FMU state is NULL", func);
        return NULL;
    }
    if (memcmp(S->magic, "FMSTATE", 8) != 0 || S->model != I->m || S->n != state_doubles(I->m)) {
        fm_log(I, FM_ERROR, "%s: FMU state was not created by this model (%s)", func, I->m->name);
        return NULL;
    }
    if (S->type != (int)I->type) {
        fm_log(I, FM_ERROR, "%s: FMU state is from a %s instance, this is %s", func,
               S->type == FM_MODEL_EXCHANGE ? "Model Exchange" : "Co-Simulation",
               I->type == FM_MODEL_EXCHANGE ? "Model Exchange" : "Co-Simulation");
        return NULL;
    }
    return S;
}

static fm_fmu_state *new_state(fm_instance *I, const char *func) {
    size_t n = state_doubles(I->m);
    fm_fmu_state *S = (fm_fmu_state *)fm_alloc(&I->cb, 1, sizeof(fm_fmu_state) + n * sizeof(double));
    if (!S) {
        fm_log(I, FM_ERROR, "%s: out of memory", func);
        return NULL;
    }
    memcpy(S->magic, "FMSTATE", 8);
    S->model = I->m;
    S->fmi = I->fmi;
    S->type = (int)I->type;
    S->n = n;
    S->prev = NULL;
    S->next = I->states;
    if (I->states) I->states->prev = S;
    I->states = S;
    return S;
}

/* Is S in I's list of outstanding states? */
static int owned(const fm_instance *I, const fm_fmu_state *S) {
    const fm_fmu_state *p;
    for (p = I->states; p; p = p->next)
        if (p == S) return 1;
    return 0;
}

fm_status fm_get_fmu_state(fm_instance *I, const char *func, void **state) {
    fm_fmu_state *S = (fm_fmu_state *)*state;
    if (S && !valid_state(I, func, S)) return FM_ERROR;
    if (S && !owned(I, S)) {
        fm_log(I, FM_ERROR, "%s: FMU state to overwrite was not created by this instance", func);
        return FM_ERROR;
    }
    if (!S && !(S = new_state(I, func))) return FM_ERROR;
    transfer(I, S->v, 1);
    *state = S;
    return FM_OK;
}

fm_status fm_set_fmu_state(fm_instance *I, const char *func, const void *state) {
    const fm_fmu_state *S = valid_state(I, func, state);
    if (!S) return FM_ERROR;
    transfer(I, (double *)S->v, 0);   /* transfer only reads when save == 0 */
    I->anc_valid = 0;
    if (!I->dirty) set_anchor(I);     /* the state's z solves its (t, x, p) */
    return FM_OK;
}

fm_status fm_free_fmu_state(fm_instance *I, const char *func, void **state) {
    fm_fmu_state *S;
    if (!*state) return FM_OK;
    if (!valid_state(I, func, *state)) return FM_ERROR;
    S = (fm_fmu_state *)*state;
    if (!owned(I, S)) {
        fm_log(I, FM_ERROR, "%s: FMU state was not created by this instance", func);
        return FM_ERROR;
    }
    if (S->prev) S->prev->next = S->next; else I->states = S->next;
    if (S->next) S->next->prev = S->prev;
    memset(S->magic, 0, sizeof S->magic);
    fm_dealloc(&I->cb, S);
    *state = NULL;
    return FM_OK;
}

/* FNV-1a, 64 bit, continued from h over n bytes. */
static uint64_t fnv1a(uint64_t h, const unsigned char *p, size_t n) {
    size_t i;
    for (i = 0; i < n; i++) {
        h ^= p[i];
        h *= 1099511628211ULL;
    }
    return h;
}

static uint64_t serial_checksum(const unsigned char *name, size_t nlen, const unsigned char *token,
                                size_t tlen, const unsigned char *payload, size_t plen) {
    uint64_t h = 14695981039346656037ULL;
    h = fnv1a(h, name, nlen);
    h = fnv1a(h, token, tlen);
    return fnv1a(h, payload, plen);
}

static int is_flag(double v) { return v == 0.0 || v == 1.0; }

/* Is v (state_doubles(m) values, the layout of transfer()) a state this
 * instance can take? 0 if so, else 1 with the reason in why. Checked before
 * anything is copied into an instance. */
static int invalid_payload(const fm_instance *I, const double *v, char *why, size_t len) {
    const fm_model *m = I->m;
    size_t n = state_doubles(m), k, off_s, off_h, off_state, off_xd, i;
    double st, ks;
    int bit = -1, b;
    for (k = 0; k < n; k++) {
        if (!isfinite(v[k])) {
            snprintf(why, len, "value %zu of the payload is not finite", k);
            return 1;
        }
    }
    off_s = 1 + 2u * m->nx + m->nu + m->np + m->nz + m->ny;
    off_h = off_s + FM_SOLVER_COUNT;
    off_state = off_h + 2;
    off_xd = off_state + 3 + FM_SOLVER_COUNT;
    for (i = 0; i < (size_t)m->np; i++) {   /* parameters within their bounds */
        const fm_variable *pv = I->vp[i];
        double val = v[1 + m->nx + m->nu + i];
        if (pv && ((pv->has_min && val < pv->min) || (pv->has_max && val > pv->max))) {
            snprintf(why, len, "parameter %s = %g is outside its bounds", pv->name, val);
            return 1;
        }
    }
    if (!(v[off_s + FM_SOLVER_RTOL] >= FM_RTOL_MIN && v[off_s + FM_SOLVER_RTOL] <= FM_RTOL_MAX)) {
        snprintf(why, len, "cs_rtol = %g is outside [%g, %g]", v[off_s + FM_SOLVER_RTOL], FM_RTOL_MIN, FM_RTOL_MAX);
        return 1;
    }
    if (!(is_flag(v[off_s + FM_SOLVER_METHOD]) || v[off_s + FM_SOLVER_METHOD] == 2.0 ||
          v[off_s + FM_SOLVER_METHOD] == 3.0) ||
        (v[off_s + FM_SOLVER_METHOD] >= 1 && !m->fwd.eval && !m->jac.eval)) {
        snprintf(why, len, "cs_method = %g is not a method of this FMU", v[off_s + FM_SOLVER_METHOD]);
        return 1;
    }
    if (!(v[off_h] >= 0)) {
        snprintf(why, len, "the proposed step %g is negative", v[off_h]);
        return 1;
    }
    st = v[off_state];
    for (b = 0; b < FM_S_COUNT; b++)
        if (st == (double)(1 << b)) bit = 1 << b;
    if (bit < 0 || (I->type == FM_CO_SIMULATION && (bit & (FM_S_EVENT | FM_S_CONT))) ||
        (I->type == FM_MODEL_EXCHANGE && (bit & (FM_S_STEP | FM_S_STEP_FAILED))) ||
        (I->fmi == 3 && (bit & (FM_S_STEP_FAILED | FM_S_ERROR)))) {
        snprintf(why, len, "machine state %g is not a state of this instance", st);
        return 1;
    }
    if (!is_flag(v[off_state + 1]) || !(v[off_state + 2] >= 0 && v[off_state + 2] <= FM_FATAL &&
                                         v[off_state + 2] == floor(v[off_state + 2]))) {
        snprintf(why, len, "the evaluation flag or the last step status is out of range");
        return 1;
    }
    for (i = 0; i < FM_SOLVER_COUNT; i++) {
        if (!is_flag(v[off_state + 3 + i])) {
            snprintf(why, len, "a solver-setting flag is out of range");
            return 1;
        }
    }
    ks = v[off_xd + m->nd + 1];
    if (!(ks >= 0 && ks <= 9007199254740992.0 && ks == floor(ks)) || (m->nd == 0 && ks != 0)) {
        snprintf(why, len, "the sample counter %g is out of range", ks);
        return 1;
    }
    if (m->nd > 0) {
        /* the next sample instant lies within one period of the state's time */
        double t = v[0], t0 = v[off_xd + m->nd];
        double next = t0 + ks * m->sample_period;
        if (!(next >= t - m->sample_period - time_tol(t) && next <= t + m->sample_period + time_tol(t))) {
            snprintf(why, len, "the sample counter %g does not match the time %g", ks, t);
            return 1;
        }
    }
    return 0;
}

static size_t serial_size(const fm_model *m) {
    return sizeof(fm_serial_header) + strlen(m->name) + strlen(m->token) + state_doubles(m) * sizeof(double);
}

fm_status fm_serialized_size(fm_instance *I, const char *func, const void *state, size_t *size) {
    if (!valid_state(I, func, state)) return FM_ERROR;
    *size = serial_size(I->m);
    return FM_OK;
}

fm_status fm_serialize(fm_instance *I, const char *func, const void *state, unsigned char buffer[],
                       size_t size) {
    const fm_model *m = I->m;
    const fm_fmu_state *S = valid_state(I, func, state);
    fm_serial_header h;
    size_t off = 0;
    if (!S) return FM_ERROR;
    if (size != serial_size(m)) {
        fm_log(I, FM_ERROR, "%s: buffer has %zu bytes, the serialized state needs %zu", func, size, serial_size(m));
        return FM_ERROR;
    }
    memset(&h, 0, sizeof h);
    memcpy(h.magic, "FMSTATE", 8);
    h.version = FM_STATE_VERSION;
    h.fmi = (uint32_t)I->fmi; h.type = (uint32_t)S->type;
    h.nx = (uint32_t)m->nx; h.nu = (uint32_t)m->nu; h.np = (uint32_t)m->np;
    h.nz = (uint32_t)m->nz; h.ny = (uint32_t)m->ny; h.ns = FM_SOLVER_COUNT;
    h.nxd = (uint32_t)m->nd;
    h.ndoubles = (uint32_t)S->n;
    h.name_len = (uint32_t)strlen(m->name);
    h.token_len = (uint32_t)strlen(m->token);
    {
        uint64_t c = serial_checksum((const unsigned char *)m->name, h.name_len,
                                     (const unsigned char *)m->token, h.token_len,
                                     (const unsigned char *)S->v, S->n * sizeof(double));
        h.checksum[0] = (uint32_t)(c & 0xffffffffu);
        h.checksum[1] = (uint32_t)(c >> 32);
    }
    memcpy(buffer, &h, sizeof h); off += sizeof h;
    memcpy(buffer + off, m->name, h.name_len); off += h.name_len;
    memcpy(buffer + off, m->token, h.token_len); off += h.token_len;
    memcpy(buffer + off, S->v, S->n * sizeof(double));
    return FM_OK;
}

fm_status fm_deserialize(fm_instance *I, const char *func, const unsigned char buffer[], size_t size,
                         void **state) {
    const fm_model *m = I->m;
    fm_serial_header h;
    const char *name, *token;
    fm_fmu_state *S;
    if (size < sizeof h) {
        fm_log(I, FM_ERROR, "%s: %zu bytes are too few for a serialized state", func, size);
        return FM_ERROR;
    }
    memcpy(&h, buffer, sizeof h);
    if (memcmp(h.magic, "FMSTATE", 8) != 0 || h.version != FM_STATE_VERSION) {
        fm_log(I, FM_ERROR, "%s: not a serialized state of format FMSTATE version %d", func, FM_STATE_VERSION);
        return FM_ERROR;
    }
    if (sizeof h + (size_t)h.name_len + h.token_len > size) {
        fm_log(I, FM_ERROR, "%s: serialized state is truncated (%zu bytes)", func, size);
        return FM_ERROR;
    }
    name = (const char *)buffer + sizeof h;
    token = name + h.name_len;
    if (h.name_len != strlen(m->name) || memcmp(name, m->name, h.name_len) != 0 ||
        h.token_len != strlen(m->token) || memcmp(token, m->token, h.token_len) != 0 ||
        h.nx != (uint32_t)m->nx || h.nu != (uint32_t)m->nu || h.np != (uint32_t)m->np ||
        h.nz != (uint32_t)m->nz || h.ny != (uint32_t)m->ny || h.ns != FM_SOLVER_COUNT ||
        h.nxd != (uint32_t)m->nd || h.ndoubles != state_doubles(m)) {
        fm_log(I, FM_ERROR, "%s: serialized state is for model %.*s token %.*s (nx %u, nu %u, np %u, nz %u, "
               "ny %u, nd %u), this is %s token %s (nx %d, nu %d, np %d, nz %d, ny %d, nd %d)", func,
               (int)h.name_len, name, (int)h.token_len, token, h.nx, h.nu, h.np, h.nz, h.ny, h.nxd,
               m->name, m->token, m->nx, m->nu, m->np, m->nz, m->ny, m->nd);
        return FM_ERROR;
    }
    if (h.fmi != (uint32_t)I->fmi) {
        fm_log(I, FM_ERROR, "%s: serialized state is from an FMI %u instance, this is FMI %d", func, h.fmi,
               I->fmi);
        return FM_ERROR;
    }
    if (h.type != (uint32_t)I->type) {
        fm_log(I, FM_ERROR, "%s: serialized state is from a %s instance", func,
               h.type == FM_MODEL_EXCHANGE ? "Model Exchange" : "Co-Simulation");
        return FM_ERROR;
    }
    if (size != serial_size(m)) {
        fm_log(I, FM_ERROR, "%s: serialized state has %zu bytes, expected %zu", func, size, serial_size(m));
        return FM_ERROR;
    }
    {
        const unsigned char *payload = buffer + sizeof h + h.name_len + h.token_len;
        size_t plen = state_doubles(m) * sizeof(double);
        uint64_t c = serial_checksum((const unsigned char *)name, h.name_len, (const unsigned char *)token,
                                     h.token_len, payload, plen);
        double *tmp;
        char why[256];
        if (h.checksum[0] != (uint32_t)(c & 0xffffffffu) || h.checksum[1] != (uint32_t)(c >> 32)) {
            fm_log(I, FM_ERROR, "%s: serialized state is corrupted (checksum mismatch)", func);
            return FM_ERROR;
        }
        tmp = (double *)fm_alloc(&I->cb, state_doubles(m), sizeof(double));
        if (!tmp) {
            fm_log(I, FM_ERROR, "%s: out of memory", func);
            return FM_ERROR;
        }
        memcpy(tmp, payload, plen);    /* aligned copy of the doubles */
        if (invalid_payload(I, tmp, why, sizeof why)) {
            fm_dealloc(&I->cb, tmp);
            fm_log(I, FM_ERROR, "%s: serialized state is invalid: %s", func, why);
            return FM_ERROR;
        }
        if (!(S = new_state(I, func))) {
            fm_dealloc(&I->cb, tmp);
            return FM_ERROR;
        }
        memcpy(S->v, tmp, plen);
        fm_dealloc(&I->cb, tmp);
    }
    *state = S;
    return FM_OK;
}
