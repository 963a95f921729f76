/*
 * cs_step.c -- a model-independent timing harness: drives an FMI 3
 * Co-Simulation FMU from C as a fast importer does and measures the thread
 * CPU time per communication step.
 *
 *     cs_step LIBRARY TOKEN H STEPS REPEATS CSV|- [set VR VALUE]... [input VR A W]...
 *             [out VR]...
 *
 * Each step sets every input VR to A * cos(W * t) (t the step's start; the
 * FMU sees a new input value every step), calls fmi3DoStep(t, H) and reads
 * every output VR with one fmi3GetFloat64 call. "set" values are given in
 * initialization mode (solver settings, parameters). The run is repeated
 * REPEATS times from a fresh instance; stdout gets one line
 *     ns_per_step <median over the repeats>
 * followed by the outputs after the last step (one "%.17g" per line); when
 * CSV is not "-", one more run before the timed ones writes time and the
 * outputs after every step there. Exit status 1 if any FMI call fails.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_clock.h"

#include "fmi3FunctionTypes.h"

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String msg) {
    (void)env;
    if (status > fmi3OK) fprintf(stderr, "[%s] %s\n", category, msg);
}

#define MAXV 256

int main(int argc, char **argv) {
    void *lib;
    fmi3InstantiateCoSimulationTYPE *inst;
    fmi3EnterInitializationModeTYPE *enter;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3SetFloat64TYPE *setf;
    fmi3GetFloat64TYPE *getf;
    fmi3DoStepTYPE *dostep;
    fmi3FreeInstanceTYPE *freei;
    unsigned int svr[MAXV], ivr[MAXV], ovr[MAXV];
    double sval[MAXV], amp[MAXV], freq[MAXV], uval[MAXV], y[MAXV], times[64];
    int ns = 0, ni = 0, no = 0, i, r, steps, repeats;
    double h;
    FILE *csv = NULL;

    if (argc < 7) {
        fprintf(stderr, "usage: cs_step LIBRARY TOKEN H STEPS REPEATS CSV|- [set VR VALUE]... "
                        "[input VR A W]... [out VR]...\n");
        return 2;
    }
    h = atof(argv[3]);
    steps = atoi(argv[4]);
    repeats = atoi(argv[5]);
    if (repeats < 1 || repeats > 64 || steps < 1) return 2;
    for (i = 7; i < argc; i++) {
        if (!strcmp(argv[i], "set") && i + 2 < argc && ns < MAXV) {
            svr[ns] = (unsigned)atol(argv[i + 1]); sval[ns++] = atof(argv[i + 2]); i += 2;
        } else if (!strcmp(argv[i], "input") && i + 3 < argc && ni < MAXV) {
            ivr[ni] = (unsigned)atol(argv[i + 1]); amp[ni] = atof(argv[i + 2]); freq[ni++] = atof(argv[i + 3]);
            i += 3;
        } else if (!strcmp(argv[i], "out") && i + 1 < argc && no < MAXV) {
            ovr[no++] = (unsigned)atol(argv[i + 1]); i += 1;
        } else {
            fprintf(stderr, "cs_step: bad argument %s\n", argv[i]);
            return 2;
        }
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "cs_step: %s\n", dlerror()); return 1; }
    inst = (fmi3InstantiateCoSimulationTYPE *)dlsym(lib, "fmi3InstantiateCoSimulation");
    enter = (fmi3EnterInitializationModeTYPE *)dlsym(lib, "fmi3EnterInitializationMode");
    exit_init = (fmi3ExitInitializationModeTYPE *)dlsym(lib, "fmi3ExitInitializationMode");
    setf = (fmi3SetFloat64TYPE *)dlsym(lib, "fmi3SetFloat64");
    getf = (fmi3GetFloat64TYPE *)dlsym(lib, "fmi3GetFloat64");
    dostep = (fmi3DoStepTYPE *)dlsym(lib, "fmi3DoStep");
    freei = (fmi3FreeInstanceTYPE *)dlsym(lib, "fmi3FreeInstance");
    if (!inst || !enter || !exit_init || !setf || !getf || !dostep || !freei) {
        fprintf(stderr, "cs_step: FMI 3 functions missing\n");
        return 1;
    }
    if (strcmp(argv[6], "-")) csv = fopen(argv[6], "w");
    for (r = csv ? -1 : 0; r < repeats; r++) {
        fmi3Instance c = inst("bench", argv[2], NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                              NULL, logger, NULL);
        double t = 0, t0;
        int k;
        fmi3Boolean ev, term, early;
        fmi3Float64 last;
        if (!c) return 1;
        if (enter(c, fmi3False, 0, 0, fmi3False, 0) > fmi3Warning) return 1;
        if (ns && setf(c, svr, ns, sval, ns) > fmi3Warning) return 1;
        if (exit_init(c) > fmi3Warning) return 1;
        t0 = cpu_ns();
        for (k = 0; k < steps; k++) {
            for (i = 0; i < ni; i++) uval[i] = amp[i] * cos(freq[i] * t);
            if (ni && setf(c, ivr, ni, uval, ni) > fmi3Warning) return 1;
            if (dostep(c, t, h, fmi3True, &ev, &term, &early, &last) > fmi3Warning) {
                fprintf(stderr, "cs_step: fmi3DoStep failed at t = %g\n", t);
                return 1;
            }
            t = t + h;
            if (getf(c, ovr, no, y, no) > fmi3Warning) return 1;
            if (r < 0) {
                fprintf(csv, "%.17g", t);
                for (i = 0; i < no; i++) fprintf(csv, ",%.17g", y[i]);
                fprintf(csv, "\n");
            }
        }
        if (r >= 0) times[r] = (cpu_ns() - t0) / steps;
        freei(c);
    }
    if (csv) fclose(csv);
    printf("ns_per_step %.6g\n", median(times, repeats));
    for (i = 0; i < no; i++) printf("%.17g\n", y[i]);
    return 0;
}
