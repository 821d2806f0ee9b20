/* kernel: closed-loop simulation kernel of one controller on its plant (the fixed part).
 *
 * This header and kernel.c, friction.h and integrators.h beside it are the fixed C of every
 * closed-loop kernel hjb-synth writes; only the plant part is generated per controller
 * (kernel_dims.h: the dimensions and kernel_constants_t, the plant's parameter-only
 * subexpressions; kernel_plant.c: plant_constants, which computes them once per run, dynamics,
 * Jacobians, law, gradient, failure predicate, contact table; synth/emit/closed_loop.py). For
 * embedded use synth amalgamates them into one translation unit NAME_closed_loop.c / .h, with
 * every public name kernel_... and KERNEL_... renamed NAME_closed_loop_... and
 * NAME_CLOSED_LOOP_...
 *
 * One compiled kernel serves a whole sweep: plant parameters, each contact's friction model and
 * parameters, the disturbance pulse, the actuator limit, the integrator and its tolerances are
 * run-time inputs.
 *
 * State y = [x (KERNEL_NX plant states, in the plant's order), z (one slot per contact:
 * KERNEL_NK), w (KERNEL_NC compensator states), t (the clock, with a compensator)],
 * KERNEL_NY = KERNEL_NX + KERNEL_NK + KERNEL_NC + KERNEL_NT. z_i is the internal state of
 * contact i's friction model (the LuGre or Dahl bristle deflection; 0 for a static model).
 * A kernel built with -DKERNEL_COMPENSATED=1 -DKERNEL_NC=n runs a friction compensator with n
 * states, of compensators.h (the
 * hook of sim/simulate.py): the controller sees its measurement, its force is added to the
 * command before the actuator limit, its n states and the clock are integrated with the rest.
 *
 * Closed loop (contract A of issue 13):
 *   u = sat(law(x)) + d(t) e_k,   xdot = f(x, u, p, F),   zdot_i = zeta_i(v_i, z_i),
 * with
 *   law       the controller's polynomial feedback (generated);
 *   sat       clip(u_j, -saturation, saturation) per input, or the identity when <= 0;
 *   d(t)      the disturbance pulse on input k (disturbance_input): amplitude for
 *             start <= t < end, else 0;
 *   f         the plant dynamics with the contact forces F as arguments (generated from the
 *             plant's full_rhs, affine in F);
 *   F_i       the friction force/torque of contact i at its sliding velocity v_i = x[iv_i],
 *             from its model (friction.h; the names of sim/friction.py):
 *     NONE        F = 0;
 *     CLASSIC     F = Fc sign(v) + Fv v, eq. (2);
 *     EXPONENTIAL F = (Fc + (Fs - Fc) exp(-(v/vs)^2)) sign(v) + Fv v, eq. (3);
 *     LUGRE       F = sigma0 z + sigma1 zdot + Fv v, zdot = v - |v| z / g(v),
 *                 g(v) = (Fc + (Fs - Fc) exp(-(v/vs)^2)) / sigma0, eqs. (4)-(6);
 *     DAHL        F = sigma0 z + Fv v, zdot = v (1 - sigma0 z sign(v) / Fc);
 *     KARNOPP     |v| >= dv: Fc sign(v) + Fv v; |v| < dv: the force that holds the contact,
 *                 clipped to +-Fs (Karnopp 1985).
 *
 * Static models (CLASSIC, EXPONENTIAL): true stick-slip per contact, the hybrid automaton of
 * sim/stick_slip.py (after Modelica's friction element) generalised to several contacts. Modes
 * FORWARD / BACKWARD (slipping, F = +-h(v) + Fv v with the sign fixed by the mode) and STUCK
 * (v_i held at 0). The contact accelerations are affine in the forces, vdot = a + B F (B: the
 * columns of f at unit forces); with S the stuck contacts the holding forces solve
 * B_SS F_S = -(a_S + B_S,rest F_rest) (Gaussian elimination with partial pivoting, at most
 * KERNEL_NK contacts). A contact at rest slips in the direction dir = +-1 in which its slip
 * would accelerate it (dir * vdot > 0, strict; vdot its acceleration at v = 0 in that slip
 * mode, with the force dir limit, limit = Fc (classic) or Fs (exponential)), else it is
 * STUCK: this is |F_req| <= limit for STUCK, the slip the way F_req pushes otherwise
 * (vdot = |dvdot/dF| (F_req - dir limit)), decided on the slip mode's own right-hand side so
 * that a slip entered always gets under way; at exactly the limit the contact is held
 * (Modelica's friction element). A slipping contact comes to rest when its velocity reaches 0;
 * a stuck one breaks away when the slip acceleration in a direction turns positive (F_req
 * crosses +-limit), decided again on the state the step reached. Switches happen at step
 * level: after each accepted step the event functions are checked at its end; a sign change
 * is located on the step's dense output by the
 * Illinois variant of regula falsi (to ~1e-15 s), and the step is redone from its start to the
 * located instant, so no step straddles a switch. Steps never cross the pulse's breakpoints; at
 * a breakpoint the stuck contacts are re-decided under the new input. KERNEL_CHATTER_EVENTS
 * switches within KERNEL_CHATTER_WINDOW seconds end the run as CHATTERING.
 * Dynamic models (LUGRE, DAHL): the mode (FORWARD / BACKWARD) fixes the sign in |v| and
 * sign(v), so no step sees their kink at v = 0; a velocity reversal is located like the end of
 * slipping (v := 0, the sign flipped; a step that starts at v = 0 takes the sign of the
 * contact's acceleration). Reversals count as switches, never as chattering.
 *
 * Failure: the plant's failure predicate as an event function g(x) (generated), failure when
 * g >= 0 (e.g. |theta| - pi/2); the crossing is located and the run ends there (FELL). A plant
 * without a failure predicate never fails.
 *
 * Integrators (integrators.h, one table): RK4 (classical fixed step h, cubic Hermite dense
 * output), DOPRI5 (Dormand-Prince 5(4), FSAL, Hairer's PI step control, 4th-order dense
 * output), DOP853 (Dormand-Prince 8(5,3), Hairer's coefficients and step control, 7th-order
 * dense output built only for steps whose interior is needed; with a dynamic contact its steps
 * are capped at h rate <= 2, rate = the bristle relaxation rate, since on the stiff bristle mode
 * its interpolant errs far more than its step ends), RODAS4 (Hairer & Wanner's stiffly accurate
 * Rosenbrock method of order 4(3) with the analytic Jacobian of kernel_linearize, for stiff
 * bristles). Error norm sqrt(mean((e_i / (atol + rtol max(|y_i|, |y1_i|)))^2)) over the plant
 * states, the internal states of dynamic contacts and the compensator's states.
 *
 * Status: OK, FELL (the failure predicate fired), DIVERGED (a state non-finite or beyond the
 * bound, at t = 0 included), CHATTERING, MAX_STEPS, STEP_TOO_SMALL, BAD_INPUT (invalid
 * argument; nothing integrated); linearize also NOT_FINITE.
 */
#ifndef KERNEL_H
#define KERNEL_H

#include "kernel_dims.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef KERNEL_COMPENSATED /* 1: the variant that runs a compensator (-D, sim/compiled.py) */
#define KERNEL_COMPENSATED 0
#endif
#ifndef KERNEL_NC /* its states (-D) */
#define KERNEL_NC 0
#endif
#define KERNEL_NT KERNEL_COMPENSATED /* the clock t as a state: compensators read the time */
#define KERNEL_NY (KERNEL_NX + KERNEL_NK + KERNEL_NC + KERNEL_NT)
/* array lengths that stay legal C when a dimension is 0 (a plant without contacts) */
#define KERNEL_NK_ARRAY (KERNEL_NK > 0 ? KERNEL_NK : 1)
#define KERNEL_NP_ARRAY (KERNEL_NP > 0 ? KERNEL_NP : 1)

/* friction models: the index of a contact's model in kernel_friction_models */
#define KERNEL_FRICTION_NONE 0
#define KERNEL_FRICTION_CLASSIC 1
#define KERNEL_FRICTION_EXPONENTIAL 2
#define KERNEL_FRICTION_LUGRE 3
#define KERNEL_FRICTION_DAHL 4
#define KERNEL_FRICTION_KARNOPP 5
#define KERNEL_N_FRICTION 6

/* friction_p[KERNEL_N_FP i + j]: parameter j of contact i; a model reads only the entries it
 * names (kernel_friction_models[].parameters). Table 2 of the paper in brackets. */
#define KERNEL_FP_FC 0     /* Coulomb level Fc (N) [0.431] */
#define KERNEL_FP_FS 1     /* static level Fs (N) [0.844] */
#define KERNEL_FP_VS 2     /* Stribeck velocity vs (m/s) [0.105] */
#define KERNEL_FP_FV 3     /* viscous coefficient Fv (N s/m) [3] */
#define KERNEL_FP_SIGMA0 4 /* bristle stiffness sigma0 (N/m) [121] */
#define KERNEL_FP_SIGMA1 5 /* bristle damping sigma1 (N s/m) [70] */
#define KERNEL_FP_DV 6     /* Karnopp stick band half-width dv (m/s) [1e-4] */
#define KERNEL_N_FP 7

/* kinds of friction model: how the contact is integrated */
#define KERNEL_KIND_FREE 0     /* F = 0 */
#define KERNEL_KIND_STICKING 1 /* static, true stick-slip (modes FORWARD/BACKWARD/STUCK) */
#define KERNEL_KIND_DYNAMIC 2  /* one internal state z; the mode is the sign of v */
#define KERNEL_KIND_BAND 3     /* Karnopp: continuous, the holding force inside the band */

/* One friction model: what sim/compiled.py reads (name, parameters, states, kind) and the
 * functions the kernel calls. fp: the contact's KERNEL_N_FP parameters followed by 1 / vs (a
 * block of KERNEL_N_FP + 1, as in kernel_t; valid reads the first KERNEL_N_FP); mode: FORWARD or
 * BACKWARD (the sign of v while the contact moves; CONTINUOUS models ignore it). */
typedef struct {
    const char *name;       /* as sim.friction.from_name */
    const char *parameters; /* the entries of fp it reads, space-separated names */
    int n_states;           /* internal states (0, or 1: z) */
    int kind;               /* KERNEL_KIND_* */
    /* force while moving (slipping, or any state of a dynamic model); *zdot: its state's rate */
    double (*force)(const double *fp, int mode, double v, double z, double *zdot);
    /* d[0..3] = dF/dv, dF/dz, dzdot/dv, dzdot/dz of force (at fixed mode) */
    void (*derivatives)(const double *fp, int mode, double v, double z, double *d);
    /* |F| - Fv |v| while slipping (static models): Fc, or the Stribeck curve */
    double (*sliding_magnitude)(const double *fp, double v);
    /* largest force the contact holds at rest (Fc, Fs; Karnopp: Fs) */
    double (*breakaway)(const double *fp);
    /* relaxation rate of z at v (1/s; dynamic models, else 0) */
    double (*bristle_rate)(const double *fp, double v);
    /* 1 if fp holds valid parameters for this model */
    int (*valid)(const double *fp);
} kernel_friction_model_t;

extern const kernel_friction_model_t kernel_friction_models[KERNEL_N_FRICTION];
/* the names of friction_p's entries, in order: "Fc", "Fs", "vs", "Fv", "sigma0", ... */
extern const char *const kernel_friction_parameter_names[KERNEL_N_FP];

/* method */
#define KERNEL_RK4 0
#define KERNEL_DOPRI5 1
#define KERNEL_DOP853 2
#define KERNEL_RODAS4 3
#define KERNEL_N_METHODS 4
/* the methods' names, by code: "rk4", "dopri5", "dop853", "rodas4" */
extern const char *const kernel_method_names[KERNEL_N_METHODS];

/* mode of a contact */
#define KERNEL_BACKWARD (-1)
#define KERNEL_STUCK 0
#define KERNEL_FORWARD 1
#define KERNEL_CONTINUOUS 2 /* NONE, KARNOPP: no switching */

/* status (return value) */
#define KERNEL_OK 0
#define KERNEL_FELL 1
#define KERNEL_DIVERGED 2
#define KERNEL_CHATTERING 3
#define KERNEL_MAX_STEPS 4
#define KERNEL_STEP_TOO_SMALL 5
#define KERNEL_BAD_INPUT (-1)
#define KERNEL_NOT_FINITE (-2) /* linearize only */

/* counts[] of simulate */
#define KERNEL_COUNT_STEPS 0    /* accepted steps (event-truncated steps included) */
#define KERNEL_COUNT_REJECTED 1 /* rejected adaptive steps */
#define KERNEL_COUNT_RHS 2      /* closed-loop right-hand-side evaluations */
#define KERNEL_COUNT_SWITCHES 3 /* mode switches (dynamic models: velocity reversals) */
#define KERNEL_COUNT_DENSE 4    /* DOP853 steps whose 7th-order dense output was built */
#define KERNEL_N_COUNTS 5

#define KERNEL_CHATTER_EVENTS 20
#define KERNEL_CHATTER_WINDOW 1e-6
#ifndef KERNEL_MAX_STEPS_DEFAULT /* step budget (accepted + rejected); -D to lower it */
#define KERNEL_MAX_STEPS_DEFAULT 100000000L
#endif
#define KERNEL_BOUND 1e6 /* default divergence threshold on max |y_i| */
/* accepted tolerances of the adaptive methods (outside: BAD_INPUT); looser than 1e-2 the run's
 * outcome changes (LuGre: the fall time moves by 0.16 s at atol 0.1, a false DIVERGED at 1e300) */
#define KERNEL_RTOL_MIN 1e-14
#define KERNEL_RTOL_MAX 1e-2
#define KERNEL_ATOL_MIN 1e-16
#define KERNEL_ATOL_MAX 1e-2
#define KERNEL_MAX_GRID 1e9 /* most grid rows of simulate: t_final / out_step */

/* The loop: model, integrator settings and state. Fill it with kernel_init; read t, y, mode,
 * u, F, status, t_fall and the counters; do not write it otherwise. No allocation. */
typedef struct {
    /* model */
    double p[KERNEL_NP_ARRAY];                  /* plant parameters (kernel_parameter_names) */
    kernel_constants_t constants;               /* their parameter-only subexpressions */
    kernel_constants_t nominal;                 /* those of a compensator's nominal plant */
    int friction[KERNEL_NK_ARRAY];              /* each contact's KERNEL_FRICTION_* */
    double fp[KERNEL_NK_ARRAY][KERNEL_N_FP + 1]; /* each contact's friction parameters, then
                                                    1 / vs */
    double pulse[3];                            /* start, end, amplitude of d(t) */
    int disturbance_input;                      /* the input d(t) acts on */
    double saturation;                          /* actuator limit, <= 0: none */
    const double *cp;                           /* compensator parameters (NULL: none) */
    int compensator, comp_input;                /* its code and the input its force acts on */
    /* integrator */
    int method;                                 /* KERNEL_RK4, _DOPRI5, _DOP853 or _RODAS4 */
    double rtol, atol;                          /* adaptive methods' tolerances */
    double h;                                   /* RK4 step; adaptive: next step (0 first) */
    double h_max;                               /* adaptive methods' largest step */
    long max_steps;
    double bound;                               /* DIVERGED beyond it (init: KERNEL_BOUND; may
                                                   be changed before the first step) */
    /* state */
    double t;
    double y[KERNEL_NY];
    int mode[KERNEL_NK_ARRAY];                  /* KERNEL_FORWARD, ... per contact */
    int status;                                 /* KERNEL_OK while running */
    double u[KERNEL_NU];                        /* actuator command sat(law(x)) at (t, y) */
    double F[KERNEL_NK_ARRAY];                  /* contact forces at (t, y) */
    double t_fall;                              /* time the failure predicate fired, else -1 */
    long n_steps, n_rejected, n_rhs, n_switches, n_dense;
    /* internals */
    double k1[KERNEL_NY];                       /* ydot at (t, y) in the current modes */
    double k1_d;                                /* the disturbance k1 was computed with */
    int k1_valid;
    double d;                                   /* disturbance of the current segment */
    double log_err_old;                         /* DOPRI5 PI memory: log of the last error */
    int rejected_last;
    int ne;                                     /* components of the error norm: the NX
                                                   plant states, then err_extra */
    int err_extra[KERNEL_NY];                   /* the dynamic contacts' z, the
                                                   compensator's states */
    int kind[KERNEL_NK_ARRAY];                  /* each contact's model kind */
    int n_holding, n_dynamic;                   /* contacts that may hold, with a z */
    int model_all;                              /* every contact's model if all share one,
                                                   else -1 */
    double switch_times[KERNEL_CHATTER_EVENTS]; /* ring buffer of the latest switches */
} kernel_t;

/* Prepare s for a run from y0 (KERNEL_NY: the plant state, then each contact's z0) at t = 0.
 * plant_p: KERNEL_NP parameters (finite). friction: KERNEL_NK model codes; friction_p:
 * KERNEL_NK x KERNEL_N_FP parameters (both may be NULL without contacts). disturbance: start,
 * end, amplitude, or NULL for none (0 <= start < end), acting on input disturbance_input.
 * saturation: actuator limit, <= 0 for none. compensator_p: NULL, or the
 * compensator's parameter block (compensators.h; required by a KERNEL_COMPENSATED kernel),
 * read during the run: keep it alive.
 * method: KERNEL_RK4 (h: the step, > 0) or
 * KERNEL_DOPRI5, KERNEL_DOP853 or KERNEL_RODAS4 (rtol in [KERNEL_RTOL_MIN, _RTOL_MAX], atol in
 * [KERNEL_ATOL_MIN, _ATOL_MAX]; h: the largest step, <= 0 for no limit).
 * Returns KERNEL_OK, KERNEL_DIVERGED if a state of y0 is beyond s->bound (KERNEL_BOUND),
 * KERNEL_FELL if the failure predicate holds at y0, or KERNEL_BAD_INPUT. */
int kernel_init(kernel_t *s, const double *y0, const double *plant_p, const int *friction,
                const double *friction_p, const double *disturbance, int disturbance_input,
                double saturation, const double *compensator_p, int method, double rtol,
                double atol, double h);

/* The embedded use case: advance the closed loop by dt > 0 (to s->t + dt exactly, in as many
 * internal steps as the method needs, with stick-slip switches and breakpoints). Returns the
 * status; once it is not KERNEL_OK the loop stays where it stopped. */
int kernel_step(kernel_t *s, double dt);

/* A whole run from t = 0 to t_final (arguments as kernel_init; bound > 0, may be INFINITY:
 * the run is DIVERGED when a state is non-finite or max |y_i| exceeds it).
 * Output: out_step > 0 (t_final / out_step at most KERNEL_MAX_GRID) writes rows at
 * t = k out_step (k = 0, 1, ...) up to the end of the run, from the dense output, plus a last
 * row at t_end if the run ended between two grid times; out_step <= 0 writes t = 0 and the end
 * of every step. Row i: out_t[i], out_x[NY i ..] (KERNEL_NY), out_u[NU i ..] (KERNEL_NU, the
 * actuator command), out_F[NK i ..] (KERNEL_NK contact forces), out_mode[NK i ..] (the contacts'
 * modes as sim.stick_slip reports them: FORWARD, STUCK, BACKWARD for sticking models,
 * CONTINUOUS otherwise). At most max_out rows are written; *n_out is the number of rows the run
 * produced (more than max_out: output truncated, the run itself complete). Any output pointer
 * may be NULL. t_end: the last time reached; y_end (NY): the state there; counts
 * (KERNEL_N_COUNTS) or NULL. Returns the status. */
int kernel_simulate(const double *y0, const double *plant_p, const int *friction,
                    const double *friction_p, const double *disturbance, int disturbance_input,
                    double saturation, const double *compensator_p, double t_final,
                    int method, double rtol, double atol,
                    double h, double bound, double out_step, double *out_t, double *out_x,
                    double *out_u, double *out_F, int *out_mode, int max_out, int *n_out,
                    double *t_end, double *y_end, long *counts);

/* The closed loop's right-hand side ydot (NY) and Jacobian J = dydot/dy (NY x NY, row-major,
 * J[i NY + j] = dydot_i/dy_j; may be NULL) at y with the contacts in modes `mode` (NK: dynamic
 * models FORWARD or BACKWARD, the sign of |v|; sticking ones FORWARD, BACKWARD or STUCK; the
 * others any) under a disturbance d on input disturbance_input; the other arguments as for
 * init. J is analytic (the plant's Jacobians differentiated by sympy, the law's gradient term by
 * term, the friction models' derivatives; a saturated input contributes none) except with a
 * stuck contact or a Karnopp contact inside its band, where the holding forces are implicit
 * functions of y: central differences. This is the Jacobian RODAS4 uses. Returns KERNEL_OK,
 * KERNEL_BAD_INPUT, or KERNEL_NOT_FINITE if an entry of ydot or J is not finite. */
int kernel_linearize(const double *y, const double *plant_p, const int *friction,
                     const double *friction_p, double saturation, const int *mode, double d,
                     int disturbance_input, double *ydot, double *J);

/* The kernel's dimensions, for a caller that sees only the library (sim/compiled.py). */
#define KERNEL_DIM_NX 0
#define KERNEL_DIM_NU 1
#define KERNEL_DIM_NP 2
#define KERNEL_DIM_NK 3
#define KERNEL_DIM_NY 4
#define KERNEL_DIM_HAS_FAILURE 5
#define KERNEL_DIM_N_FRICTION 6
#define KERNEL_DIM_N_FP 7
#define KERNEL_DIM_N_METHODS 8
#define KERNEL_DIM_NC 9
#define KERNEL_DIM_COMPENSATED 10
#define KERNEL_N_DIMENSIONS 11
extern const int kernel_dimensions[KERNEL_N_DIMENSIONS];

/* The plant part's facts (generated): names in the plant's order. */
extern const char *const kernel_state_names[KERNEL_NX];
extern const char *const kernel_input_names[KERNEL_NU];
extern const char *const kernel_parameter_names[KERNEL_NP_ARRAY]; /* "" when KERNEL_NP = 0 */
extern const double kernel_parameter_defaults[KERNEL_NP_ARRAY];

/* A contact of the plant: its name, the state that is its sliding velocity, and the friction
 * parameters the plant declares for it ("name=value" pairs, space-separated; the model's own
 * defaults for the rest). */
typedef struct {
    const char *name;
    int velocity;           /* index of v in x */
    int position;           /* index of the state whose rate is v, or -1 */
    const char *parameters; /* e.g. "Fc=0.431 Fs=0.844" */
} kernel_contact_t;

extern const kernel_contact_t kernel_contacts[KERNEL_NK_ARRAY]; /* name "" when KERNEL_NK = 0 */

/* The name of compensator `code` (compensators.h), NULL past the last. */
const char *kernel_compensator_name(int code);

/* The compensator's signals on n rows of states (KERNEL_NY each, as simulate writes them):
 * its force (n), the state the controller sees (n x KERNEL_NX) and the law's command there
 * (n x KERNEL_NU). Nothing in a kernel that is not KERNEL_COMPENSATED. */
void kernel_compensator_signals(const double *compensator_p, const double *rows, int n,
                                double *force, double *measured, double *command);

#ifdef __cplusplus
}
#endif

#endif /* KERNEL_H */
