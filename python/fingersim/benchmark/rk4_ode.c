/*
 * rk4_ode.c -- the fixed-step baseline of the benchmark: the classical
 * Runge-Kutta method of order 4 on a model's generated ODE kernel
 * (FM_MODEL.ode of <Model>_model.c, linked with <Model>_kernels.c), with
 * N substeps per communication step and the inputs held over each step,
 * as the FMU's Co-Simulation step sees them. Models whose ODE uses implicit
 * unknowns are refused (the FMU's Newton solve has no counterpart here).
 *
 *     rk4_ode H STEPS SUBSTEPS REPEATS CSV|- [input INDEX A W]...
 *
 * Each step sets input u[INDEX] = A cos(W t) (t the step's start). Thread
 * CPU time per communication step: "ns_per_step <median>" on stdout, then
 * the states after the last step; with CSV, one untimed run first writes
 * time and the states after every step.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_clock.h"

#include "fm_model.h"

#define MAXV 256

int main(int argc, char **argv) {
    const fm_model *m = &FM_MODEL;
    long long sz_arg, sz_res, sz_iw, sz_w;
    const double **arg;
    double **res, *w, x[MAXV], xs[MAXV], k[4][MAXV], u[MAXV], p[MAXV], z[MAXV], xd[MAXV], t, times[64];
    long long *iw;
    int idx[MAXV], ni = 0, i, r, steps, sub, repeats;
    double amp[MAXV], freq[MAXV], H;
    FILE *csv = NULL;
    if (argc < 6) {
        fprintf(stderr, "usage: rk4_ode H STEPS SUBSTEPS REPEATS CSV|- [input INDEX A W]...\n");
        return 2;
    }
    H = atof(argv[1]);
    steps = atoi(argv[2]);
    sub = atoi(argv[3]);
    repeats = atoi(argv[4]);
    if (m->ode_uses_z || m->nx > MAXV || m->nu > MAXV || m->np > MAXV || m->nz > MAXV || m->nd > MAXV ||
        repeats < 1 || repeats > 64 || sub < 1 || steps < 1) {
        fprintf(stderr, "rk4_ode: model or arguments not supported\n");
        return 2;
    }
    for (i = 6; i + 3 < argc + 0 && ni < MAXV; i += 4) {
        if (strcmp(argv[i], "input")) return 2;
        idx[ni] = atoi(argv[i + 1]); amp[ni] = atof(argv[i + 2]); freq[ni] = atof(argv[i + 3]);
        if (idx[ni] < 0 || idx[ni] >= m->nu) return 2;
        ni++;
    }
    m->ode.work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    arg = calloc((size_t)sz_arg + 6, sizeof *arg);
    res = calloc((size_t)sz_res + 1, sizeof *res);
    iw = calloc((size_t)sz_iw + 1, sizeof *iw);
    w = calloc((size_t)sz_w + 1, sizeof *w);
    if (!arg || !res || !iw || !w) return 1;
    if (strcmp(argv[5], "-")) csv = fopen(argv[5], "w");
    for (r = csv ? -1 : 0; r < repeats; r++) {
        double t0;
        int s, j, st;
        for (i = 0; i < m->nvars; i++) {
            const fm_variable *v = &m->vars[i];
            if (v->kind == FM_STATE) x[v->index] = v->start;
            if (v->kind == FM_INPUT) u[v->index] = v->start;
            if (v->kind == FM_PARAMETER) p[v->index] = v->start;
            if (v->kind == FM_DISCRETE) xd[v->index] = v->start;
        }
        for (i = 0; i < m->nz; i++) z[i] = m->z_guess[i];
        t = 0;
        t0 = cpu_ns();
        for (s = 0; s < steps; s++) {
            double h = H / sub;
            for (i = 0; i < ni; i++) u[idx[i]] = amp[i] * cos(freq[i] * t);
            for (j = 0; j < sub; j++) {
                double tj = t + j * h;
                const double cs[4] = {0, 0.5, 0.5, 1};
                for (st = 0; st < 4; st++) {
                    double ts = tj + cs[st] * h;
                    for (i = 0; i < m->nx; i++) xs[i] = st == 0 ? x[i] : x[i] + cs[st] * h * k[st - 1][i];
                    arg[0] = &ts; arg[1] = xs; arg[2] = u; arg[3] = p; arg[4] = z; arg[5] = xd;
                    res[0] = k[st];
                    if (m->ode.eval(arg, res, iw, w, 0)) return 1;
                }
                for (i = 0; i < m->nx; i++) x[i] += h / 6 * (k[0][i] + 2 * k[1][i] + 2 * k[2][i] + k[3][i]);
            }
            t += H;
            if (r < 0) {
                fprintf(csv, "%.17g", t);
                for (i = 0; i < m->nx; i++) fprintf(csv, ",%.17g", x[i]);
                fprintf(csv, "\n");
            }
        }
        if (r >= 0) times[r] = (cpu_ns() - t0) / steps;
    }
    if (csv) fclose(csv);
    printf("ns_per_step %.6g\n", median(times, repeats));
    for (i = 0; i < m->nx; i++) printf("%.17g\n", x[i]);
    return 0;
}
