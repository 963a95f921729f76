/*
 * fm_model.h -- the contract between the generic fingersim FMI runtime and
 * the per-model code that the exporter generates.
 *
 * The runtime (fm_runtime.c, fmi2.c, fmi3.c) is written by hand once, for all
 * models. Every model-specific fact reaches it through one constant table of
 * type fm_model, named FM_MODEL, which the generated file <Model>_model.c
 * defines together with the CasADi-generated kernels it points at.
 *
 * Conventions
 *  - All numeric vectors are dense double arrays.
 *  - t: time; x: continuous states (nx); u: inputs (nu); p: parameters (np);
 *    z: implicit unknowns (nz), defined by 0 = resid(t, x, u, p, z, xd);
 *    xd: discrete-time states (nd), held constant between sample instants;
 *    xdot: state derivatives (nx); y: outputs (ny).
 *  - Discrete-time states (nd > 0) are sampled at t_k = t_start + k * sample_period
 *    (t_start: the experiment's start time, k = 0, 1, ...): at t_k the runtime
 *    solves z and evaluates the model with the current inputs and then sets
 *    xd = update(t_k, x, u, p, z, xd). Only Co-Simulation performs samples, so
 *    such a model is cs_only (see fm_runtime.c, fm_do_step, for the details).
 *  - Every kernel has the CasADi calling convention
 *        int k(const double **arg, double **res, long long *iw, double *w, int mem)
 *    and its work-size query
 *        int k_work(long long *sz_arg, long long *sz_res, long long *sz_iw, long long *sz_w).
 *    A kernel returns 0 on success. Kernels are thread-safe and reentrant
 *    given separate work arrays (mem is always 0).
 *  - A kernel pointer is NULL where the model has nothing to compute
 *    (e.g. solve/resid when nz == 0, asserts when na == 0, update when nd == 0).
 *  - The generated table uses C99 designated initializers, so the order of the
 *    fields of fm_model below is free; fields not given are 0 / NULL.
 */
#ifndef FM_MODEL_H
#define FM_MODEL_H

typedef int (*fm_eval_t)(const double **arg, double **res, long long *iw, double *w, int mem);
typedef int (*fm_work_t)(long long *sz_arg, long long *sz_res, long long *sz_iw, long long *sz_w);

typedef struct {
    fm_eval_t eval;   /* NULL: not present */
    fm_work_t work;
} fm_kernel;

/* What a variable is, from the runtime's point of view. */
typedef enum {
    FM_TIME = 0,      /* the independent variable (value reference 0) */
    FM_STATE,         /* x[index]; may also be an FMI output (see xml) */
    FM_DERIVATIVE,    /* xdot[index] = der(x[index]) */
    FM_INPUT,         /* u[index] */
    FM_PARAMETER,     /* p[index] */
    FM_OUTPUT,        /* y[index] */
    FM_SOLVER,        /* solver setting s[index] (runtime-owned parameter) */
    FM_DISCRETE       /* xd[index]: discrete-time state; read-only after initialization */
} fm_kind;

/* Index into fm_model.solver_start / instance solver settings. */
enum {
    FM_SOLVER_RTOL = 0,   /* relative tolerance of the co-simulation integrator */
    FM_SOLVER_METHOD,     /* co-simulation integrator: 0 Dormand-Prince 5(4) (explicit),
                             1 RODAS3 (Rosenbrock, L-stable), 2 extrapolated linearly implicit
                             Euler (stiff), 3 exponential Rosenbrock exprb43 (stiff); 1, 2 and 3
                             use the Jacobian (jac, else fwd); the
                             default (solver_start) is chosen per model by the generator */
    FM_SOLVER_COUNT
};

typedef struct {
    const char *name;      /* FMI variable name */
    unsigned int vr;       /* value reference; FMI 2 and FMI 3 use the same one */
    fm_kind kind;
    int index;             /* index into the vector named by kind */
    int tunable;           /* parameters only: 1 if it may change after initialization */
    double start;          /* start value: inputs, parameters, continuous and discrete states
                              (all states are initial = "exact") start from it */
    int has_min, has_max;
    double min, max;       /* inclusive bounds; checked by fmiSet* (inputs and states with a
                              tolerance, see fm_runtime.c) and after evaluation (warnings) */
} fm_variable;

typedef struct {
    const char *name;              /* model identifier */
    const char *token;             /* FMI 2 guid / FMI 3 instantiationToken */
    int nx, nu, np, ny, nz, na;    /* sizes; na = number of assertions */
    int nd;                        /* number of discrete-time states xd */
    double sample_period;          /* > 0 if nd > 0: distance of the sample instants */
    int cs_only;                   /* 1: no Model Exchange interface (required if nd > 0) */
    int ode_uses_z;                /* 0: ode does not depend on z (CasADi sparsity), so the
                                      co-simulation integrator evaluates its stages without
                                      solving the implicit equations; z is solved (and the
                                      assertions checked) at the end of every step */
    int ode_uses_t;                /* 1: ode depends on t (CasADi sparsity): the Rosenbrock and
                                      extrapolation methods need df/dt */
    int ode_const;                 /* 1: ode depends on none of t, x, z (CasADi sparsity), so it is
                                      constant between the samples of u and xd: the co-simulation
                                      step integrates it exactly, x += h * xdot */
    int jac_const;                 /* 1: d xdot / d x (z eliminated) depends on p only (CasADi
                                      sparsity): der(x) is affine in x, so where it also does not
                                      depend on t the exponential method (cs_method 3) is exact in
                                      one step and keeps phi_1(h J) while h and p are unchanged */
    int nvars;
    const fm_variable *vars;       /* sorted by value reference, vars[0] is time */

    const double *z_guess;         /* nz: initial guess of the implicit unknowns */
    const double *z_nominal;       /* nz: scale of each z for the convergence test */
    const double *x_nominal;       /* nx: nominal values of the states */
    const char *const *resid_names;      /* nz: what each residual means, for messages */
    const char *const *assert_messages;  /* na: message when assertion k fails */
    int nb;                        /* number of branch indicators (0: none) */
    const double *branch_sign;     /* nb: sign (+1/-1) of each indicator on the model's branch */
    const char *const *branch_names;     /* nb: what each indicator is, for messages */
    double resid_tol;              /* |r_k| <= resid_tol * (1 + |scale|) means solved */

    /* Kernels. Argument lists (arg[]) and result lists (res[]):
     *   solve  (t, x, u, p, zguess, xd)          -> (z)         Newton on resid from zguess
     *   resid  (t, x, u, p, z, xd)               -> (r)         nz residuals
     *   ode    (t, x, u, p, z, xd)               -> (xdot)
     *   out    (t, x, u, p, z, xd)               -> (y)
     *   asserts(t, x, u, p, z, xd)               -> (a)         a[k] > 0 means assertion k holds
     *   branch (t, x, u, p, z, xd)               -> (b)         sign(b[k]) == branch_sign[k] on the
     *                                              model's solution branch of the implicit equations
     *   update (t, x, u, p, z, xd)               -> (xd_next)   discrete states after a sample
     *   fwd    (t, x, u, p, z, xd, dx, du, dp)   -> (dxdot, dy) forward directional derivative
     *                                              of (xdot, y) along (dx, du, dp) at fixed xd,
     *                                              z eliminated by the implicit function theorem
     *   adj    (t, x, u, p, z, xd, bxdot, by)    -> (bx, bu, bp) the transpose of fwd
     *   jac    (t, x, u, p, z, xd)               -> (J)         d xdot / d x, nx x nx column major
     *                                              (z eliminated; NULL: columns from fwd)
     *   closed (t, x, u, p, zguess, xd)          -> (z)         closed-form solution of resid = 0
     *                                              (NULL: none; derived from the structure of the
     *                                              residuals, see closed_form.py; zguess picks
     *                                              between roots where no branch indicator does);
     *                                              checked like a Newton result, Newton the fallback
     */
    fm_kernel branch, solve, resid, ode, out, asserts, update, fwd, adj, closed, jac;

    const double *solver_start;    /* FM_SOLVER_COUNT default solver settings */

    double default_start_time, default_stop_time, default_step;
} fm_model;

extern const fm_model FM_MODEL;

#endif /* FM_MODEL_H */
