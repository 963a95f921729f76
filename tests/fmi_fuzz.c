/*
 * fmi_fuzz.c -- a seeded FMI call-sequence fuzzer, a leak cycle and a thread
 * check for one fingersim FMU, compiled together with the FMU's own sources
 * (tests/test_fmu_fuzz.py builds it with -fsanitize=address,undefined):
 *
 *   cc -std=c99 -DFMI_VERSION=2|3 -I<fmi headers> -I<sources> fmi_fuzz.c <every .c file of sources> -lm -lpthread
 *
 *   fmi_fuzz fuzz SEED NSEQ NCALLS   random legal and illegal call sequences
 *   fmi_fuzz cycle N                 N instantiate/step/state round trip/free cycles
 *   fmi_fuzz threads                 8 instances in threads, bit-identical to one
 *
 * The oracle is the FMI state machine as the standard states it (written
 * here independently of the runtime's masks):
 *  - a call in a state where the standard does not allow it returns Error;
 *  - a call that returns Error takes the instance into FMI 2's state "error"
 *    (FMI 2.0.4, 2.1.3: only SetFMUstate, Reset, FreeInstance continue; the
 *    getters for debugging) or FMI 3's Terminated (FMI 3.0, 2.3.1), so every
 *    later call the standard does not allow there must be refused too;
 *  - return codes and messages agree: a call returning Warning, Discard or
 *    Error logs a message of that status, no call logs a message worse than
 *    the status it returns; FMI 3 with loggingOn = false never calls the
 *    logger, FMI 2 with loggingOn = false never sends the call trace;
 *  - no call returns Fatal; a getter that returns OK or Warning returns
 *    finite values;
 *  - state invariants: SetFMUstate gives back bit for bit the values read
 *    when the state was taken; an FMI 3 doStep returning OK reports
 *    lastSuccessfulTime = currentCommunicationPoint + communicationStepSize.
 * Each failure prints the seed of its sequence; exit status 1 if any failed.
 * Only the model table (FM_MODEL: the token, the variables, the sizes) is
 * read from the FMU's generated code.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fm_model.h"
#if FMI_VERSION == 2
#include "fmi2Functions.h"
#else
#include "fmi3Functions.h"
#endif

/* ---- abstract states (one bit each) ------------------------------------ */
enum { S_INST = 1, S_INIT = 2, S_EVENT = 4, S_CONT = 8, S_STEP = 16, S_FAILED = 32, S_TERM = 64,
       S_ERR = 128, S_ALL = 255 };
/* the state a call returning Error leaves the instance in */
#if FMI_VERSION == 2
#define S_AFTER_ERROR S_ERR
#else
#define S_AFTER_ERROR S_TERM
#endif
#define MAXVARS 512

static const fm_model *M = &FM_MODEL;

/* what the campaign reached (printed, so that a run that exercises nothing shows) */
static struct { long calls, steps_ok, steps_discarded, init_ok, restored, blobs_rejected, errors, recovered,
                  compared; } stats;

/* ---- random numbers (xorshift64*) --------------------------------------- */
typedef struct { uint64_t s; } rng_t;
static uint64_t rnd(rng_t *r) {
    r->s ^= r->s >> 12; r->s ^= r->s << 25; r->s ^= r->s >> 27;
    return r->s * 2685821657736338717ULL;
}
static int ri(rng_t *r, int n) { return (int)(rnd(r) % (uint64_t)n); }
static double ur(rng_t *r) { return (double)(rnd(r) >> 11) / 9007199254740992.0; }

/* a value: mostly plausible, sometimes hostile */
static double value(rng_t *r, const fm_variable *v) {
    switch (ri(r, 10)) {
    case 0: return NAN;
    case 1: return ri(r, 2) ? INFINITY : -INFINITY;
    case 2: return ri(r, 2) ? 1e300 : -1e300;
    case 3: return v && v->has_min ? v->min - 1e-9 : -1.0;
    case 4: return v && v->has_max ? v->max + 1e-9 : 1.0;
    default: return v ? v->start + (ur(r) - 0.5) * 0.2 * (1.0 + fabs(v->start)) : ur(r);
    }
}

/* ---- logging ------------------------------------------------------------ */
typedef struct {
    int n_msgs, n_errors, n_trace;
    int last_status;
    int worst;         /* worst status logged since the last reset (-1: none) */
} logbook;

#if FMI_VERSION == 2
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    logbook *L = (logbook *)env;
    (void)name; (void)message;
    L->n_msgs++;
    L->last_status = status;
    if ((int)status > L->worst) L->worst = (int)status;
    if (category && strcmp(category, "logCalls") == 0) L->n_trace++;
    if (status >= fmi2Error) L->n_errors++;
}
#else
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    logbook *L = (logbook *)env;
    (void)message;
    L->n_msgs++;
    L->last_status = status;
    if ((int)status > L->worst) L->worst = (int)status;
    if (category && strcmp(category, "logCalls") == 0) L->n_trace++;
    if (status >= fmi3Error) L->n_errors++;
}
#endif

/* ---- one instance ------------------------------------------------------ */
typedef struct {
    void *c;
    int cs;            /* 1: Co-Simulation, 0: Model Exchange */
    int logging_on;    /* loggingOn given at instantiation */
    int st;            /* abstract state */
    double t;          /* the FMU's time as the harness believes it (CS) */
    logbook log;
    void *fmu_states[4];
    int slot_st[4];    /* abstract state and time when each FMU state was taken */
    double slot_t[4];
    double slot_v[4][MAXVARS];   /* every variable read right after the state was taken */
    int slot_has_v[4];
    unsigned char *blob;
    size_t blob_size;
    int failures;
    unsigned long long seed;
#if FMI_VERSION == 2
    fmi2CallbackFunctions cb;   /* must outlive the instance */
#endif
} inst_t;

#define FAIL(I, ...) do { \
    fprintf(stderr, "FAIL seed %llu (%s, %s): ", (I)->seed, M->name, (I)->cs ? "CS" : "ME"); \
    fprintf(stderr, __VA_ARGS__); fputc('\n', stderr); (I)->failures++; } while (0)


/* Are status messages delivered? FMI 3: only with loggingOn; FMI 2: always
 * (loggingOn switches the debug trace only). */
static int messages_on(const inst_t *I) {
#if FMI_VERSION == 2
    (void)I;
    return 1;
#else
    return I->logging_on;
#endif
}

/* Check the status of a call made in abstract state I->st (the log's worst
 * status was reset before the call) and move the abstract state to the
 * error state on Error. allowed: the states where the standard allows it.
 * Returns 1 if the call succeeded (OK/Warning, or Discard), 0 otherwise. */
static int check(inst_t *I, const char *what, int allowed, int status) {
    if (status == 4) FAIL(I, "%s returned Fatal", what);
    if (!(allowed & I->st) && status < 3)
        FAIL(I, "%s returned %d in state %d, where the standard does not allow it", what, status, I->st);
    if (messages_on(I) && status >= 1 && status <= 3 && I->log.worst != status)
        FAIL(I, "%s returned %d, but the worst message it logged has status %d", what, status, I->log.worst);
    if (I->log.worst > status && status <= 3)
        FAIL(I, "%s logged a message of status %d but returned %d", what, I->log.worst, status);
    if (status == 3) { I->st = S_AFTER_ERROR; stats.errors++; }
    return status <= 2;
}

#define CALL(I, what, allowed, expr) \
    ((I)->log.worst = -1, check((I), (what), (allowed), (int)(expr)))
/* the same, keeping the status in st */
#define CALLST(I, what, allowed, st, expr) \
    ((I)->log.worst = -1, (st) = (int)(expr), check((I), (what), (allowed), (st)))

static unsigned int random_vr(rng_t *r) {
    if (ri(r, 12) == 0) return (unsigned int)(M->vars[M->nvars - 1].vr + 1 + (unsigned)ri(r, 5));
    return M->vars[ri(r, M->nvars)].vr;
}

static const fm_variable *var_of(unsigned int vr) {
    int i;
    for (i = 0; i < M->nvars; i++) if (M->vars[i].vr == vr) return &M->vars[i];
    return NULL;
}

static void check_finite(inst_t *I, const char *what, const double *v, size_t n) {
    size_t i;
    for (i = 0; i < n; i++)
        if (!isfinite(v[i])) { FAIL(I, "%s returned OK with a non-finite value %g", what, v[i]); return; }
}

static void instantiate(inst_t *I, int cs, int logging_on) {
    I->cs = cs;
    I->logging_on = logging_on;
    memset(&I->log, 0, sizeof I->log);
    I->log.worst = -1;
#if FMI_VERSION == 2
    I->cb.logger = logger;
    I->cb.allocateMemory = calloc;
    I->cb.freeMemory = free;
    I->cb.stepFinished = NULL;
    I->cb.componentEnvironment = &I->log;
    I->c = fmi2Instantiate("fuzz", cs ? fmi2CoSimulation : fmi2ModelExchange, M->token, "", &I->cb, fmi2False,
                           logging_on);
#else
    if (cs)
        I->c = fmi3InstantiateCoSimulation("fuzz", M->token, "", fmi3False, logging_on, fmi3False, fmi3False,
                                           NULL, 0, &I->log, logger, NULL);
    else
        I->c = fmi3InstantiateModelExchange("fuzz", M->token, "", fmi3False, logging_on, &I->log, logger);
#endif
    I->st = S_INST;
    I->t = M->default_start_time;
}

static void free_instance(inst_t *I) {
#if FMI_VERSION == 2
    fmi2FreeInstance(I->c);   /* frees outstanding FMU states too */
#else
    fmi3FreeInstance(I->c);
#endif
    memset(I->fmu_states, 0, sizeof I->fmu_states);
    free(I->blob);
    I->blob = NULL;
    I->c = NULL;
}

/* ---- the calls ---------------------------------------------------------- */
#if FMI_VERSION == 2
#define GET_MASK  (S_INIT | S_EVENT | S_CONT | S_STEP | S_FAILED | S_TERM | S_ERR)
#define SET_MASK  (S_INST | S_INIT | S_EVENT | S_CONT | S_STEP)
#define TERM_MASK (S_EVENT | S_CONT | S_STEP | S_FAILED)
#define DER_MASK  (S_INIT | S_EVENT | S_CONT | S_TERM | S_ERR)                     /* ME derivatives */
#define DIR_MASK  (S_INIT | S_EVENT | S_CONT | S_STEP | S_FAILED | S_TERM | S_ERR)  /* directional */
#else
#define GET_MASK  (S_INST | S_INIT | S_EVENT | S_CONT | S_STEP | S_TERM)
#define SET_MASK  (S_INST | S_INIT | S_EVENT | S_CONT | S_STEP)
#define TERM_MASK (S_EVENT | S_CONT | S_STEP)
#define DER_MASK  (S_INIT | S_EVENT | S_CONT | S_TERM)
#define DIR_MASK  (S_INIT | S_EVENT | S_CONT | S_STEP | S_TERM)
#endif

/* Read every variable into v (one call per variable, so that one failing
 * variable does not hide the others); 1 if all reads returned OK. */
static int read_all(inst_t *I, double *v) {
    int i, st, all = 1;
    for (i = 0; i < M->nvars && i < MAXVARS; i++) {
        unsigned int vr = M->vars[i].vr;
#if FMI_VERSION == 2
        CALLST(I, "fmi2GetReal", GET_MASK, st, fmi2GetReal(I->c, &vr, 1, &v[i]));
#else
        CALLST(I, "fmi3GetFloat64", GET_MASK, st, fmi3GetFloat64(I->c, &vr, 1, &v[i], 1));
#endif
        if (st != 0) all = 0;
        if (st == 3) return 0;
    }
    return all;
}

static void one_call(inst_t *I, rng_t *r) {
    int ok, k = ri(r, 17);
    stats.calls++;
    /* progress through the life cycle more often than chance would; out of
     * the error state by Reset or by restoring an FMU state */
    if (I->st == S_AFTER_ERROR && ri(r, 2)) k = (int[]){12, 8, 9}[ri(r, 3)];
    else if (I->st == S_INST && ri(r, 2)) k = 0;
    else if (I->st == S_INIT && ri(r, 2)) k = 1;
    else if (I->st == S_STEP && ri(r, 3) == 0) k = 2;
    unsigned int vr[4];
    double val[4];
    size_t n = (size_t)ri(r, 4) + 1, i;
    for (i = 0; i < n; i++) { vr[i] = random_vr(r); val[i] = value(r, var_of(vr[i])); }
    switch (k) {
    case 0: {   /* enter initialization (FMI 2: with SetupExperiment) */
        double start = ri(r, 8) ? M->default_start_time : (ri(r, 2) ? NAN : 1.0);
        double stop = ri(r, 4) ? M->default_stop_time : (ri(r, 2) ? -1.0 : 1e9);
        double tol = ri(r, 4) ? 1e-8 : (ri(r, 2) ? 100.0 : -1.0);
        int tol_def = ri(r, 2), stop_def = ri(r, 2);
#if FMI_VERSION == 2
        ok = CALL(I, "fmi2SetupExperiment", S_INST, fmi2SetupExperiment(I->c, tol_def, tol, start, stop_def, stop));
        if (!ok) break;
        ok = CALL(I, "fmi2EnterInitializationMode", S_INST, fmi2EnterInitializationMode(I->c));
#else
        ok = CALL(I, "fmi3EnterInitializationMode", S_INST,
                  fmi3EnterInitializationMode(I->c, tol_def, tol, start, stop_def, stop));
#endif
        if (ok && I->st == S_INST) { I->st = S_INIT; I->t = start; }
        break;
    }
    case 1:
#if FMI_VERSION == 2
        ok = CALL(I, "fmi2ExitInitializationMode", S_INIT, fmi2ExitInitializationMode(I->c));
#else
        ok = CALL(I, "fmi3ExitInitializationMode", S_INIT, fmi3ExitInitializationMode(I->c));
#endif
        if (ok && I->st == S_INIT) { I->st = I->cs ? S_STEP : S_EVENT; stats.init_ok++; }
        break;
    case 2: case 3: {   /* doStep: mostly at the right time, sometimes wrong, odd sizes */
        double h = ri(r, 6) ? M->default_step * (0.5 + ur(r) * 3) :
                   (double[]){0.0, -1e-3, NAN, 1e6, 1e-300, 10.0}[ri(r, 6)];
        double tc = ri(r, 8) ? I->t : I->t + 0.5;
        int st;
#if FMI_VERSION == 2
        ok = CALLST(I, "fmi2DoStep", I->cs ? S_STEP : 0, st, fmi2DoStep(I->c, tc, h, fmi2True));
        if (I->cs && I->st == S_STEP && st <= 1) { I->t = tc + h; stats.steps_ok++; }
        if (I->cs && I->st == S_STEP && st == 2) { I->st = S_FAILED; stats.steps_discarded++; }
#else
        {
            fmi3Boolean ev, term, early;
            fmi3Float64 last;
            ok = CALLST(I, "fmi3DoStep", I->cs ? S_STEP : 0, st,
                        fmi3DoStep(I->c, tc, h, fmi3True, &ev, &term, &early, &last));
            if (I->cs && I->st == S_STEP && st <= 1 &&
                !(fabs(last - (tc + h)) <= 1e-12 * fmax(1.0, fabs(tc + h))))
                FAIL(I, "fmi3DoStep(%.17g, %.17g) returned %d with lastSuccessfulTime = %.17g", tc, h, st, last);
            if (I->cs && I->st == S_STEP && st <= 1) { I->t = tc + h; stats.steps_ok++; }
            if (I->cs && I->st == S_STEP && st == 2) stats.steps_discarded++;
        }
#endif
        (void)ok;
        break;
    }
    case 4: case 5:
#if FMI_VERSION == 2
        CALL(I, "fmi2SetReal", SET_MASK, fmi2SetReal(I->c, vr, n, val));
#else
        CALL(I, "fmi3SetFloat64", SET_MASK, fmi3SetFloat64(I->c, vr, n, val, n));
#endif
        break;
    case 6: {
        int st;
#if FMI_VERSION == 2
        CALLST(I, "fmi2GetReal", GET_MASK, st, fmi2GetReal(I->c, vr, n, val));
#else
        CALLST(I, "fmi3GetFloat64", GET_MASK, st, fmi3GetFloat64(I->c, vr, n, val, n));
#endif
        if (st <= 1) check_finite(I, "GetReal", val, n);
        break;
    }
    case 7: {   /* get an FMU state into a random slot */
        int slot = ri(r, 4);
#if FMI_VERSION == 2
        ok = CALL(I, "fmi2GetFMUstate", S_ALL, fmi2GetFMUstate(I->c, &I->fmu_states[slot]));
#else
        ok = CALL(I, "fmi3GetFMUState", S_ALL, fmi3GetFMUState(I->c, &I->fmu_states[slot]));
#endif
        if (ok) {
            I->slot_st[slot] = I->st;
            I->slot_t[slot] = I->t;
            I->slot_has_v[slot] = (GET_MASK & I->st) && M->nvars <= MAXVARS && read_all(I, I->slot_v[slot]);
        }
        break;
    }
    case 8: {   /* restore one (the abstract state follows the state's own) */
        int slot = ri(r, 4);
        if (!I->fmu_states[slot]) break;
#if FMI_VERSION == 2
        ok = CALL(I, "fmi2SetFMUstate", S_ALL, fmi2SetFMUstate(I->c, I->fmu_states[slot]));
#else
        ok = CALL(I, "fmi3SetFMUState", S_ALL, fmi3SetFMUState(I->c, I->fmu_states[slot]));
#endif
        if (ok) {
            double now[MAXVARS];
            int was_error = I->st == S_AFTER_ERROR, i2;
            I->st = I->slot_st[slot];
            I->t = I->slot_t[slot];
            stats.restored++;
            if (was_error) stats.recovered++;
            if (I->slot_has_v[slot] && read_all(I, now)) {
                stats.compared++;
                for (i2 = 0; i2 < M->nvars; i2++)
                    if (memcmp(&now[i2], &I->slot_v[slot][i2], sizeof(double)) != 0) {
                        FAIL(I, "after SetFMUstate %s = %.17g, when the state was taken %.17g", M->vars[i2].name,
                             now[i2], I->slot_v[slot][i2]);
                        break;
                    }
            }
        }
        break;
    }
    case 9: {   /* serialize a state, corrupt it (or not), deserialize */
        int slot = ri(r, 4);
        size_t size = 0;
        void *back = NULL;
        int st;
        if (!I->fmu_states[slot]) break;
#if FMI_VERSION == 2
        if (!CALL(I, "fmi2SerializedFMUstateSize", S_ALL, fmi2SerializedFMUstateSize(I->c, I->fmu_states[slot], &size)))
            break;
        free(I->blob);
        I->blob = (unsigned char *)malloc(size);
        I->blob_size = size;
        if (!CALL(I, "fmi2SerializeFMUstate", S_ALL,
                  fmi2SerializeFMUstate(I->c, I->fmu_states[slot], (fmi2Byte *)I->blob, size)))
            break;
#else
        if (!CALL(I, "fmi3SerializedFMUStateSize", S_ALL, fmi3SerializedFMUStateSize(I->c, I->fmu_states[slot], &size)))
            break;
        free(I->blob);
        I->blob = (unsigned char *)malloc(size);
        I->blob_size = size;
        if (!CALL(I, "fmi3SerializeFMUState", S_ALL, fmi3SerializeFMUState(I->c, I->fmu_states[slot], I->blob, size)))
            break;
#endif
        switch (ri(r, 4)) {
        case 0: break;                                                    /* intact */
        case 1: I->blob[ri(r, (int)size)] ^= (unsigned char)(1 + ri(r, 255)); break;   /* one byte */
        case 2: size = (size_t)ri(r, (int)size); break;                   /* truncated */
        default: {                                                        /* a hostile double */
            size_t at = size >= 8 ? (size_t)ri(r, (int)(size - 7)) : 0;
            double d = (double[]){NAN, 1e300, -1.0, 0.0, INFINITY}[ri(r, 5)];
            if (size >= 8) memcpy(I->blob + at, &d, 8);
        }
        }
#if FMI_VERSION == 2
        CALLST(I, "fmi2DeSerializeFMUstate", S_ALL, st, fmi2DeSerializeFMUstate(I->c, (const fmi2Byte *)I->blob, size, &back));
#else
        CALLST(I, "fmi3DeserializeFMUState", S_ALL, st, fmi3DeserializeFMUState(I->c, I->blob, size, &back));
#endif
        if (st >= 3) stats.blobs_rejected++;
        if (st <= 1 && back) {
            if (I->fmu_states[(slot + 1) % 4]) {
#if FMI_VERSION == 2
                fmi2FreeFMUstate(I->c, &I->fmu_states[(slot + 1) % 4]);
#else
                fmi3FreeFMUState(I->c, &I->fmu_states[(slot + 1) % 4]);
#endif
            }
            I->fmu_states[(slot + 1) % 4] = back;
            I->slot_st[(slot + 1) % 4] = I->slot_st[slot];
            I->slot_t[(slot + 1) % 4] = I->slot_t[slot];
            /* a blob that was corrupted yet accepted need not give the same values */
            I->slot_has_v[(slot + 1) % 4] = 0;
        }
        break;
    }
    case 10: {
        int slot = ri(r, 4);
#if FMI_VERSION == 2
        CALL(I, "fmi2FreeFMUstate", S_ALL, fmi2FreeFMUstate(I->c, &I->fmu_states[slot]));
#else
        CALL(I, "fmi3FreeFMUState", S_ALL, fmi3FreeFMUState(I->c, &I->fmu_states[slot]));
#endif
        break;
    }
    case 11:
#if FMI_VERSION == 2
        ok = CALL(I, "fmi2Terminate", TERM_MASK, fmi2Terminate(I->c));
#else
        ok = CALL(I, "fmi3Terminate", TERM_MASK, fmi3Terminate(I->c));
#endif
        if (ok && (I->st & TERM_MASK)) I->st = S_TERM;
        break;
    case 12:
        if (I->st != S_AFTER_ERROR && ri(r, 3)) break;   /* rarer: Reset (except out of the error state) */
#if FMI_VERSION == 2
        ok = CALL(I, "fmi2Reset", S_ALL, fmi2Reset(I->c));
#else
        ok = CALL(I, "fmi3Reset", S_ALL, fmi3Reset(I->c));
#endif
        if (ok) {
            if (I->st == S_AFTER_ERROR) stats.recovered++;
            I->st = S_INST;
            I->t = M->default_start_time;
        }
        break;
    case 13: {   /* Model Exchange: time and states */
        double x[64];
        size_t nx = M->nx < 64 ? (size_t)M->nx : 64;
        for (i = 0; i < nx; i++) x[i] = value(r, NULL);
#if FMI_VERSION == 2
        CALL(I, "fmi2SetTime", I->cs ? 0 : (S_EVENT | S_CONT), fmi2SetTime(I->c, ur(r)));
        if (nx) CALL(I, "fmi2SetContinuousStates", I->cs ? 0 : S_CONT, fmi2SetContinuousStates(I->c, x, nx));
#else
        CALL(I, "fmi3SetTime", I->cs ? 0 : (S_EVENT | S_CONT), fmi3SetTime(I->c, ur(r)));
        if (nx) CALL(I, "fmi3SetContinuousStates", I->cs ? 0 : S_CONT, fmi3SetContinuousStates(I->c, x, nx));
#endif
        break;
    }
    case 14: {
        double dx[64];
        size_t nx = M->nx < 64 ? (size_t)M->nx : 64;
        int st;
        if (!nx) break;
#if FMI_VERSION == 2
        CALLST(I, "fmi2GetDerivatives", I->cs ? 0 : DER_MASK, st, fmi2GetDerivatives(I->c, dx, nx));
#else
        CALLST(I, "fmi3GetContinuousStateDerivatives", I->cs ? 0 : DER_MASK, st,
               fmi3GetContinuousStateDerivatives(I->c, dx, nx));
#endif
        if (st <= 1) check_finite(I, "GetDerivatives", dx, nx);
        break;
    }
    case 15:   /* mode switches */
#if FMI_VERSION == 2
        if (ri(r, 2)) {
            ok = CALL(I, "fmi2EnterContinuousTimeMode", I->cs ? 0 : S_EVENT, fmi2EnterContinuousTimeMode(I->c));
            if (ok && !I->cs && I->st == S_EVENT) I->st = S_CONT;
        } else {
            ok = CALL(I, "fmi2EnterEventMode", I->cs ? 0 : (S_EVENT | S_CONT), fmi2EnterEventMode(I->c));
            if (ok && !I->cs && (I->st & (S_EVENT | S_CONT))) I->st = S_EVENT;
        }
#else
        if (ri(r, 2)) {
            ok = CALL(I, "fmi3EnterContinuousTimeMode", I->cs ? 0 : S_EVENT, fmi3EnterContinuousTimeMode(I->c));
            if (ok && !I->cs && I->st == S_EVENT) I->st = S_CONT;
        } else {
            /* CS with hasEventMode = false: never allowed */
            ok = CALL(I, "fmi3EnterEventMode", I->cs ? 0 : S_CONT, fmi3EnterEventMode(I->c));
            if (ok && !I->cs && I->st == S_CONT) I->st = S_EVENT;
        }
#endif
        break;
    default: {   /* directional derivative */
        double seed[4], sens[4];
        int st;
        for (i = 0; i < n; i++) seed[i] = value(r, NULL);
#if FMI_VERSION == 2
        CALLST(I, "fmi2GetDirectionalDerivative", DIR_MASK, st,
               fmi2GetDirectionalDerivative(I->c, vr, n, vr, n, seed, sens));
#else
        CALLST(I, "fmi3GetDirectionalDerivative", DIR_MASK, st,
               fmi3GetDirectionalDerivative(I->c, vr, n, vr, n, seed, n, sens, n));
#endif
        if (st <= 1) check_finite(I, "GetDirectionalDerivative", sens, n);
        break;
    }
    }
}

static int fuzz(unsigned long long seed0, int nseq, int ncalls) {
    int s, k, failures = 0;
    for (s = 0; s < nseq; s++) {
        inst_t I;
        rng_t r;
        memset(&I, 0, sizeof I);
        I.seed = seed0 + (unsigned long long)s;
        r.s = I.seed * 0x9E3779B97F4A7C15ULL + 1;
        instantiate(&I, M->cs_only ? 1 : ri(&r, 2), ri(&r, 2));
        if (!I.c) { FAIL(&I, "instantiation failed"); failures++; continue; }
        for (k = 0; k < ncalls; k++) one_call(&I, &r);
#if FMI_VERSION == 3
        if (!I.logging_on && I.log.n_msgs)
            FAIL(&I, "loggingOn = false, yet the FMU called logMessage %d times", I.log.n_msgs);
#endif
        if (!I.logging_on && I.log.n_trace)
            FAIL(&I, "loggingOn = false, yet the FMU sent %d call-trace messages", I.log.n_trace);
        free_instance(&I);
        failures += I.failures;
    }
    printf("%s FMI %d: %d sequences of %d calls from seed %llu, %d failures (%ld calls: %ld initializations, "
           "%ld steps OK, %ld discarded, %ld states restored, %ld state blobs rejected, %ld errors, "
           "%ld recoveries from the error state, %ld restored states compared)\n", M->name, FMI_VERSION,
           nseq, ncalls, seed0, failures, stats.calls, stats.init_ok, stats.steps_ok, stats.steps_discarded,
           stats.restored, stats.blobs_rejected, stats.errors, stats.recovered, stats.compared);
    return failures ? 1 : 0;
}

/* ---- a deterministic run (leak cycle, threads) --------------------------- */
/* Instantiate (CS), initialize, 20 steps, keep two FMU states and a
 * deserialized copy without freeing them, read every variable; out gets the
 * values (nvars doubles). Returns 0 on success. */
static int deterministic(double *out) {
    inst_t I;
    int k, i, bad = 0;
    void *s1 = NULL, *s2 = NULL, *s3 = NULL;
    unsigned char *blob;
    size_t size = 0;
    memset(&I, 0, sizeof I);
    instantiate(&I, 1, 0);
    if (!I.c) return 1;
#if FMI_VERSION == 2
    bad |= fmi2SetupExperiment(I.c, fmi2False, 0, M->default_start_time, fmi2False, 0) > fmi2Warning;
    bad |= fmi2EnterInitializationMode(I.c) > fmi2Warning;
    bad |= fmi2ExitInitializationMode(I.c) > fmi2Warning;
    for (k = 0; k < 20; k++)
        bad |= fmi2DoStep(I.c, M->default_start_time + k * M->default_step, M->default_step, fmi2True) > fmi2Warning;
    bad |= fmi2GetFMUstate(I.c, &s1) != fmi2OK;
    bad |= fmi2GetFMUstate(I.c, &s2) != fmi2OK;
    bad |= fmi2SerializedFMUstateSize(I.c, s1, &size) != fmi2OK;
    blob = (unsigned char *)malloc(size);
    bad |= fmi2SerializeFMUstate(I.c, s1, (fmi2Byte *)blob, size) != fmi2OK;
    bad |= fmi2DeSerializeFMUstate(I.c, (const fmi2Byte *)blob, size, &s3) != fmi2OK;
    bad |= fmi2SetFMUstate(I.c, s3) != fmi2OK;
    for (i = 0; i < M->nvars; i++) {
        fmi2ValueReference vr = M->vars[i].vr;
        bad |= fmi2GetReal(I.c, &vr, 1, &out[i]) > fmi2Warning;
    }
#else
    bad |= fmi3EnterInitializationMode(I.c, fmi3False, 0, M->default_start_time, fmi3False, 0) > fmi3Warning;
    bad |= fmi3ExitInitializationMode(I.c) > fmi3Warning;
    for (k = 0; k < 20; k++) {
        fmi3Boolean ev, term, early;
        fmi3Float64 last;
        bad |= fmi3DoStep(I.c, M->default_start_time + k * M->default_step, M->default_step, fmi3True,
                          &ev, &term, &early, &last) > fmi3Warning;
    }
    bad |= fmi3GetFMUState(I.c, &s1) != fmi3OK;
    bad |= fmi3GetFMUState(I.c, &s2) != fmi3OK;
    bad |= fmi3SerializedFMUStateSize(I.c, s1, &size) != fmi3OK;
    blob = (unsigned char *)malloc(size);
    bad |= fmi3SerializeFMUState(I.c, s1, blob, size) != fmi3OK;
    bad |= fmi3DeserializeFMUState(I.c, blob, size, &s3) != fmi3OK;
    bad |= fmi3SetFMUState(I.c, s3) != fmi3OK;
    for (i = 0; i < M->nvars; i++) {
        fmi3ValueReference vr = M->vars[i].vr;
        bad |= fmi3GetFloat64(I.c, &vr, 1, &out[i], 1) > fmi3Warning;
    }
#endif
    free(blob);
    free_instance(&I);   /* s1, s2, s3 are still outstanding: FreeInstance frees them */
    return bad;
}

static int cycle(int n) {
    double *out = (double *)calloc((size_t)M->nvars, sizeof(double));
    int k, bad = 0;
    for (k = 0; k < n; k++) bad |= deterministic(out);
    free(out);
    printf("%s FMI %d: %d cycles%s\n", M->name, FMI_VERSION, n, bad ? ", a call failed" : "");
    return bad;
}

#define NTHREADS 8
typedef struct { double *out; int bad; } job_t;
static void *worker(void *arg) {
    job_t *j = (job_t *)arg;
    int k;
    for (k = 0; k < 5; k++) j->bad |= deterministic(j->out);
    return NULL;
}

static int threads(void) {
    pthread_t th[NTHREADS];
    job_t jobs[NTHREADS];
    double *ref = (double *)calloc((size_t)M->nvars, sizeof(double));
    int i, bad = deterministic(ref);
    for (i = 0; i < NTHREADS; i++) {
        jobs[i].out = (double *)calloc((size_t)M->nvars, sizeof(double));
        jobs[i].bad = 0;
        pthread_create(&th[i], NULL, worker, &jobs[i]);
    }
    for (i = 0; i < NTHREADS; i++) {
        pthread_join(th[i], NULL);
        bad |= jobs[i].bad;
        if (memcmp(jobs[i].out, ref, (size_t)M->nvars * sizeof(double)) != 0) {
            fprintf(stderr, "FAIL %s: thread %d differs from the single-thread run\n", M->name, i);
            bad = 1;
        }
        free(jobs[i].out);
    }
    free(ref);
    printf("%s FMI %d: %d threads%s\n", M->name, FMI_VERSION, NTHREADS, bad ? " FAILED" : " bit-identical");
    return bad;
}

int main(int argc, char **argv) {
    if (argc >= 5 && strcmp(argv[1], "fuzz") == 0)
        return fuzz(strtoull(argv[2], NULL, 10), atoi(argv[3]), atoi(argv[4]));
    if (argc >= 3 && strcmp(argv[1], "cycle") == 0) return cycle(atoi(argv[2]));
    if (argc >= 2 && strcmp(argv[1], "threads") == 0) return threads();
    fprintf(stderr, "usage: %s fuzz SEED NSEQ NCALLS | cycle N | threads\n", argv[0]);
    return 2;
}
