/*
 * kernels.c -- the floor of the benchmark: a model's generated kernels called
 * directly, without the FMU runtime (no FMI calls, no checks, no integrator):
 * per point, the implicit unknowns (the closed-form kernel where the model
 * has one, else the Newton kernel warm-started from the previous point) and
 * the outputs. Linked with <Model>_kernels.c and <Model>_model.c.
 *
 *     kernels POINTS NX NU REPEATS CSV
 *
 * POINTS: one line per point, NX states then NU inputs (comma separated);
 * parameters and discrete states are the model's start values, time 0.
 * "ns_per_step <median>" (per point) on stdout, then the outputs of the last
 * point; CSV gets 0 and the outputs of every point (untimed run first).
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
#define MAXP 100000

static int eval(const fm_kernel *k, const double **arg, double **res, long long *iw, double *w) {
    return k->eval(arg, res, iw, w, 0);
}

int main(int argc, char **argv) {
    const fm_model *m = &FM_MODEL;
    const fm_kernel *ks[3] = {&m->closed, &m->solve, &m->out};
    long long sz_arg = 6, sz_res = 1, sz_iw = 0, sz_w = 0;
    const double **arg;
    double **res, *w, *pts, p[MAXV], xd[MAXV], z[MAXV], zg[MAXV], y[MAXV], t = 0, times[64];
    long long *iw;
    int nx, nu, repeats, npts = 0, i, r, k, c;
    FILE *f, *csv;
    if (argc < 6) { fprintf(stderr, "usage: kernels POINTS NX NU REPEATS CSV\n"); return 2; }
    nx = atoi(argv[2]); nu = atoi(argv[3]); repeats = atoi(argv[4]);
    if (nx != m->nx || nu != m->nu || m->ny > MAXV || m->nz > MAXV || m->np > MAXV || m->nd > MAXV ||
        repeats < 1 || repeats > 64) {
        fprintf(stderr, "kernels: sizes do not match the model\n");
        return 2;
    }
    pts = malloc(sizeof(double) * (size_t)(nx + nu) * MAXP);
    f = fopen(argv[1], "r");
    if (!pts || !f) return 1;
    while (npts < MAXP) {
        for (c = 0; c < nx + nu; c++)
            if (fscanf(f, c ? ",%lf" : "%lf", &pts[(size_t)npts * (nx + nu) + c]) != 1) break;
        if (c < nx + nu) break;
        npts++;
    }
    fclose(f);
    if (npts == 0) return 2;
    for (k = 0; k < 3; k++) {
        long long a = 0, rr = 0, iwn = 0, wn = 0;
        if (!ks[k]->eval) continue;
        ks[k]->work(&a, &rr, &iwn, &wn);
        if (a > sz_arg) sz_arg = a;
        if (rr > sz_res) sz_res = rr;
        if (iwn > sz_iw) sz_iw = iwn;
        if (wn > sz_w) sz_w = wn;
    }
    arg = calloc((size_t)sz_arg, sizeof *arg);
    res = calloc((size_t)sz_res, sizeof *res);
    iw = calloc((size_t)sz_iw + 1, sizeof *iw);
    w = calloc((size_t)sz_w + 1, sizeof *w);
    if (!arg || !res || !iw || !w) return 1;
    for (i = 0; i < m->nvars; i++) {
        const fm_variable *v = &m->vars[i];
        if (v->kind == FM_PARAMETER) p[v->index] = v->start;
        if (v->kind == FM_DISCRETE) xd[v->index] = v->start;
    }
    csv = fopen(argv[5], "w");
    if (!csv) return 1;
    for (r = -1; r < repeats; r++) {
        double t0;
        for (i = 0; i < m->nz; i++) zg[i] = m->z_guess[i];
        t0 = cpu_ns();
        for (k = 0; k < npts; k++) {
            const double *x = &pts[(size_t)k * (nx + nu)], *u = x + nx;
            arg[0] = &t; arg[1] = x; arg[2] = u; arg[3] = p; arg[4] = zg; arg[5] = xd;
            if (m->nz > 0) {
                res[0] = z;
                if (eval(m->closed.eval ? &m->closed : &m->solve, arg, res, iw, w)) return 1;
                memcpy(zg, z, sizeof(double) * (size_t)m->nz);
            }
            arg[4] = zg;
            res[0] = y;
            if (m->ny > 0 && eval(&m->out, arg, res, iw, w)) return 1;
            if (r < 0) {
                fprintf(csv, "0");
                for (i = 0; i < m->ny; i++) fprintf(csv, ",%.17g", y[i]);
                fprintf(csv, "\n");
            }
        }
        if (r >= 0) times[r] = (cpu_ns() - t0) / npts;
    }
    fclose(csv);
    printf("ns_per_step %.6g\n", median(times, repeats));
    for (i = 0; i < m->ny; i++) printf("%.17g\n", y[i]);
    return 0;
}
