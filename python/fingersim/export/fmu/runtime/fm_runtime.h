/*
 * fm_runtime.h -- the generic, FMI-version independent part of the fingersim
 * FMU runtime.
 *
 * One fm_instance holds everything a running FMU needs: the model table
 * (FM_MODEL, see fm_model.h), the numeric state (t, x, u, p, z, xdot, y and
 * the solver settings s), the state machine, the importer's callbacks and
 * work buffers sized once from the kernels' *_work queries.
 *
 * fmi2.c and fmi3.c are thin adapters: each FMI function checks the call
 * sequence with fm_check() and then delegates to one fm_* operation below.
 * Every operation takes the name of the calling FMI function ("func") so
 * that messages can say who failed.
 *
 * Status codes have the numeric values of both fmi2Status and fmi3Status.
 * No global mutable state: instances are independent (thread-safe per
 * instance).
 */
#ifndef FM_RUNTIME_H
#define FM_RUNTIME_H

#include <stddef.h>
#include "fm_model.h"

typedef enum {
    FM_OK = 0, FM_WARNING = 1, FM_DISCARD = 2, FM_ERROR = 3, FM_FATAL = 4
} fm_status;

typedef enum { FM_MODEL_EXCHANGE = 0, FM_CO_SIMULATION = 1 } fm_type;

/* States of the FMI state machine, one bit each (FM_S_STEP is fmi2
 * stepComplete / fmi3 Step Mode; FM_S_STEP_FAILED and FM_S_ERROR exist only
 * in FMI 2). A call that returns Error leaves the instance in FMI 2's state
 * "error" and in FMI 3's Terminated (FMI 3.0, super state FMU State Setable):
 * from there only the calls the standard allows in that state succeed (getters
 * for debugging, the FMU-state functions, Reset, FreeInstance). */
enum {
    FM_S_INSTANTIATED = 1 << 0,
    FM_S_INIT         = 1 << 1,
    FM_S_EVENT        = 1 << 2,
    FM_S_CONT         = 1 << 3,
    FM_S_STEP         = 1 << 4,
    FM_S_STEP_FAILED  = 1 << 5,
    FM_S_TERMINATED   = 1 << 6,
    FM_S_ERROR        = 1 << 7,
    FM_S_COUNT        = 8,
    FM_S_ANY          = (1 << 8) - 1,
    /* flags that may be or-ed into a mask given to fm_check() */
    FM_ONLY_ME        = 1 << 16,   /* function exists for Model Exchange only */
    FM_ONLY_CS        = 1 << 17    /* function exists for Co-Simulation only */
};

/* Log categories (bit masks); names in fm_log_category_names. */
enum {
    FM_LOG_CALLS   = 1 << 0,   /* "logCalls": trace of every FMI call */
    FM_LOG_WARNING = 1 << 1,   /* "logStatusWarning" */
    FM_LOG_DISCARD = 1 << 2,   /* "logStatusDiscard" */
    FM_LOG_ERROR   = 1 << 3,   /* "logStatusError" */
    FM_LOG_FATAL   = 1 << 4,   /* "logStatusFatal" */
    FM_LOG_ALL     = (1 << 5) - 1
};
#define FM_LOG_NCATEGORIES 5

/* Generic function pointer: the importer's logger is stored as one of these
 * and cast back to its real type by the version-specific bridge. */
typedef void (*fm_fnptr)(void);

/* Delivers one finished message to the importer (written by fmi2.c / fmi3.c). */
typedef void (*fm_log_bridge)(fm_fnptr logger, void *env, const char *instance_name,
                              fm_status status, const char *category, const char *message);

typedef struct {
    fm_log_bridge bridge;                      /* NULL: no logging */
    fm_fnptr logger;                           /* the importer's logger */
    void *env;                                 /* its componentEnvironment / instanceEnvironment */
    void *(*alloc)(size_t nobj, size_t size);  /* zeroing allocator; NULL: calloc */
    void (*free)(void *obj);                   /* NULL: free */
} fm_callbacks;

typedef struct fm_instance fm_instance;

/* ---- life cycle ------------------------------------------------------- */

/* Check token and model table, allocate everything, set start values.
 * Returns NULL (after logging the reason) on failure. fmi is 2 or 3. */
fm_instance *fm_instantiate(int fmi, fm_type type, const char *func, const char *instance_name,
                            const char *token, const fm_callbacks *cb, int logging_on);
void fm_free_instance(fm_instance *I);   /* also frees FMU states the importer did not free */
fm_status fm_reset(fm_instance *I);                 /* back to instantiated, start values */

/* ---- state machine, logging ------------------------------------------- */

int fm_state(const fm_instance *I);
void fm_set_machine_state(fm_instance *I, int state);
fm_type fm_instance_type(const fm_instance *I);
const fm_model *fm_instance_model(const fm_instance *I);

/* 1 if the call is allowed in the current state (and for this instance
 * type); otherwise logs "func: called in state X, allowed in Y" and returns 0. */
int fm_check(fm_instance *I, const char *func, int mask);

/* 1 (after logging "func: argument[] is NULL") if ptr is NULL and n > 0. */
int fm_null(fm_instance *I, const char *func, const char *what, const void *ptr, size_t n);

#if defined(__MINGW32__)
/* MinGW: check C99 formats (%zu); fm_runtime.c selects MinGW's C99 stdio */
#define FM_FORMAT(f, a) __attribute__((format(gnu_printf, f, a)))
#elif defined(__GNUC__)
#define FM_FORMAT(f, a) __attribute__((format(printf, f, a)))
#else
#define FM_FORMAT(f, a)
#endif
/* Category from status. Logging with status Error (or Fatal) also puts the
 * instance into the error state (see FM_S_ERROR): every call that returns
 * Error logs its reason with fm_log first, so the two cannot differ. */
void fm_log(fm_instance *I, fm_status status, const char *fmt, ...) FM_FORMAT(3, 4);
void fm_log_call(fm_instance *I, const char *fmt, ...) FM_FORMAT(2, 3);               /* category logCalls */
int fm_logging_calls(const fm_instance *I);                             /* logCalls enabled? */
fm_status fm_set_debug_logging(fm_instance *I, const char *func, int on,
                               size_t n, const char *const categories[]);
extern const char *const fm_log_category_names[FM_LOG_NCATEGORIES];

/* ---- initialization --------------------------------------------------- */

/* fmi2SetupExperiment / arguments of fmi3EnterInitializationMode. A tolerance
 * outside the runtime's range is used clipped, with a warning; a defined stop
 * time makes fmiDoStep beyond it an error. */
fm_status fm_setup_experiment(fm_instance *I, const char *func, int tolerance_defined,
                              double tolerance, double start_time, int stop_defined, double stop_time);
fm_status fm_enter_initialization(fm_instance *I, const char *func);
/* Ends initialization; the instance goes to next_state on success. */
fm_status fm_exit_initialization(fm_instance *I, const char *func, int next_state);

/* ---- values ----------------------------------------------------------- */

fm_status fm_set_real(fm_instance *I, const char *func, const unsigned int vr[], size_t n,
                      const double value[]);
fm_status fm_get_real(fm_instance *I, const char *func, const unsigned int vr[], size_t n,
                      double value[]);
/* For getters/setters of types the model does not have (Integer, Int32, ...):
 * OK for n == 0, else an error naming the first value reference. */
fm_status fm_no_variables(fm_instance *I, const char *func, const char *type_name,
                          const unsigned int vr[], size_t n);
/* Evaluate now if anything changed (z, xdot, y). (Not "fm_update": that is
 * the generated discrete-state update kernel.) */
fm_status fm_refresh(fm_instance *I, const char *func);

/* ---- model exchange --------------------------------------------------- */

fm_status fm_set_time(fm_instance *I, const char *func, double t);
fm_status fm_set_states(fm_instance *I, const char *func, const double x[], size_t nx);
fm_status fm_get_states(fm_instance *I, const char *func, double x[], size_t nx);
fm_status fm_get_derivatives(fm_instance *I, const char *func, double xdot[], size_t nx);
fm_status fm_get_nominals(fm_instance *I, const char *func, double nominal[], size_t nx);
fm_status fm_get_event_indicators(fm_instance *I, const char *func, double g[], size_t ng);

/* ---- co-simulation ---------------------------------------------------- */

/* Integrate over [t, t + h] with the method of the solver setting cs_method,
 * performing the sample instants of the discrete states in [t, t + h) on the
 * way (see fm_runtime.c). On FM_DISCARD the instance is back at t (x, z, xd,
 * sample counter, step size proposal restored). */
fm_status fm_do_step(fm_instance *I, const char *func, double current_time, double h);
double fm_time(const fm_instance *I);
double fm_last_successful_time(const fm_instance *I);
fm_status fm_last_step_status(const fm_instance *I);
/* FMI 3 co-simulation: eventModeUsed given at instantiation */
void fm_set_event_mode_used(fm_instance *I, int used);
int fm_event_mode_used(const fm_instance *I);

/* ---- derivatives ------------------------------------------------------ */

/* sensitivity[i] = sum_j d unknown[i] / d known[j] * seed[j] */
fm_status fm_directional_derivative(fm_instance *I, const char *func,
                                    const unsigned int unknowns[], size_t n_unknowns,
                                    const unsigned int knowns[], size_t n_knowns,
                                    const double seed[], double sensitivity[]);
/* sensitivity[j] = sum_i seed[i] * d unknown[i] / d known[j] */
fm_status fm_adjoint_derivative(fm_instance *I, const char *func,
                                const unsigned int unknowns[], size_t n_unknowns,
                                const unsigned int knowns[], size_t n_knowns,
                                const double seed[], double sensitivity[]);

/* ---- FMU state -------------------------------------------------------- */

/* *state == NULL: allocate a new one; else reuse that state of this model. */
fm_status fm_get_fmu_state(fm_instance *I, const char *func, void **state);
fm_status fm_set_fmu_state(fm_instance *I, const char *func, const void *state);
fm_status fm_free_fmu_state(fm_instance *I, const char *func, void **state);
fm_status fm_serialized_size(fm_instance *I, const char *func, const void *state, size_t *size);
fm_status fm_serialize(fm_instance *I, const char *func, const void *state,
                       unsigned char buffer[], size_t size);
fm_status fm_deserialize(fm_instance *I, const char *func, const unsigned char buffer[],
                         size_t size, void **state);

#endif /* FM_RUNTIME_H */
