/* kernel.c: the fixed part of every closed-loop kernel (see kernel.h for the model, the
 * methods and the interface). One translation unit with the plant part (kernel_plant.c),
 * the friction models (friction.h), the compensators (compensators.h) and the integrators
 * (integrators.h), which it includes.
 */
#include "kernel.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#ifndef M_PI /* not in strict C99's math.h; the generated failure predicate may use it */
#define M_PI 3.14159265358979323846
#endif

#define NX KERNEL_NX
#define NU KERNEL_NU
#define NP KERNEL_NP
#define NK KERNEL_NK
#define NY KERNEL_NY
#define NKA KERNEL_NK_ARRAY
#define NC KERNEL_NC
#define IW (NX + NK)  /* the compensator's first state */
#define IT (NY - 1)   /* the clock (KERNEL_COMPENSATED) */
#define DOP853_STIFF_CAP 2.0 /* largest h * (bristle relaxation rate) of a DOP853 step */
#define EPS 2.220446049250313e-16
#define TINY 2.2250738585072014e-308 /* DBL_MIN: an event value of 0 lowered below 0 */

#define BACKWARD KERNEL_BACKWARD
#define STUCK KERNEL_STUCK
#define FORWARD KERNEL_FORWARD
#define CONTINUOUS KERNEL_CONTINUOUS

typedef kernel_t loop_t;

/* Inlining hints where the compiler's own choice costs instructions per right-hand side. */
#if defined(__GNUC__)
#define ALWAYS_INLINE inline __attribute__((always_inline))
#define NOINLINE __attribute__((noinline))
#else
#define ALWAYS_INLINE inline
#define NOINLINE
#endif

/* max and min of the step control and error norms: fmax and fmin without their NaN rules, so
 * the compiler emits one instruction instead of a libm call (a NaN error norm is rejected
 * either way). */
static double larger(double a, double b) { return a > b ? a : b; }
static double smaller(double a, double b) { return a < b ? a : b; }

/* ------------------------------------------------------- the plant part (generated) */

/* plant_constants(p, k): k = the parameter-only subexpressions of the three functions below
 * (kernel_constants_t of kernel_dims.h), once per run;
 * plant_dynamics(x, uf, p, k, xdot): xdot = f(x, u, p, F), uf = [u (NU), F (NK)];
 * plant_jacobian(x, uf, p, k, A, B): A = df/dx (NX x NX), B = df/d(u, F) (NX x (NU + NK));
 * plant_columns(x, uf, p, k, xdot, C): xdot = f(x, u, p, F) and C = df/dF (NX x NK) in one
 * call;
 * feedback_law(x, u); feedback_gradient(x, G): G[j NX + i] = du_j/dx_i;
 * failure_value(x): g(x), failure when >= 0 (KERNEL_HAS_FAILURE);
 * PARAMETER_SIGN[NP]: 1 a parameter must be > 0, 2 >= 0, 0 any finite value;
 * the tables kernel_state_names ... kernel_contacts of kernel.h. */
#include "kernel_plant.c"

#include "friction.h"

#include "compensators.h"

/* ------------------------------------------------------------------------ closed loop */

static const kernel_friction_model_t *model_of(const loop_t *s, int i)
{
    return &kernel_friction_models[s->friction[i]];
}

static double disturbance_at(const loop_t *s, double t)
{
    return (t >= s->pulse[0] && t < s->pulse[1]) ? s->pulse[2] : 0.0;
}

/* uf[0..NU) = sat(law(x) + compensator force) + d on the disturbed input, the law applied to
 * what the controller sees (the compensator's measurement); sat(...) to u_out, the law's
 * command to command (may be NULL). */
static void input_forces(const loop_t *s, double d, const double *y, double *uf, double *u_out,
                         double *command)
{
#if KERNEL_COMPENSATED
    const compensator_t *k = &COMPENSATORS[s->compensator];
    double seen[NX];
    k->measurement(s->cp, y[IT], y, y + IW, seen);
    feedback_law(seen, uf);
    if (command) memcpy(command, uf, sizeof(double) * NU);
    uf[s->comp_input] += k->force(s->cp, y[IT], y, y + IW);
#else
    feedback_law(y, uf);
    if (command) memcpy(command, uf, sizeof(double) * NU);
#endif
    if (s->saturation > 0.0)
        for (int j = 0; j < NU; ++j) {
            if (uf[j] > s->saturation) uf[j] = s->saturation;
            if (uf[j] < -s->saturation) uf[j] = -s->saturation;
        }
    if (u_out) memcpy(u_out, uf, sizeof(double) * NU);
    uf[NU == 1 ? 0 : s->disturbance_input] += d; /* one input: the index known here */
}

/* Does contact i, of model kind `kind`, hold (a stuck sticking contact, a Karnopp contact in
 * its band)? */
static inline int held_as(const loop_t *s, int kind, const int *mode, int i, const double *y)
{
    if (kind == KERNEL_KIND_STICKING) return mode[i] == STUCK;
    if (kind == KERNEL_KIND_BAND)
        return fabs(y[kernel_contacts[i].velocity]) < s->fp[i][KERNEL_FP_DV];
    return 0;
}

static inline int held(const loop_t *s, const int *mode, int i, const double *y)
{
    return held_as(s, s->kind[i], mode, i, y);
}

/* Contact i's force while it moves under friction model `model` (friction.h), *zdot its
 * internal state's rate. */
static inline double moving_force_as(const loop_t *s, int model, const int *mode, int i,
                                     const double *y, double *zdot)
{
    return friction_force(model, s->fp[i], mode[i], y[kernel_contacts[i].velocity], y[NX + i],
                          zdot);
}

static inline double moving_force(const loop_t *s, const int *mode, int i, const double *y,
                                  double *zdot)
{
    return moving_force_as(s, s->friction[i], mode, i, y, zdot);
}

/* Solve A x = b (n x n, n <= NK) in place by Gaussian elimination with partial pivoting;
 * x to b. 0 if singular. */
static int solve_small(double A[NKA][NKA], double *b, int n)
{
    if (n == 1) { /* one held contact: the same division, without the elimination's loops */
        if (A[0][0] == 0.0) return 0;
        b[0] /= A[0][0];
        return 1;
    }
    for (int k = 0; k < n; ++k) {
        int p = k;
        for (int i = k + 1; i < n; ++i)
            if (fabs(A[i][k]) > fabs(A[p][k])) p = i;
        if (A[p][k] == 0.0) return 0;
        if (p != k) {
            for (int j = 0; j < n; ++j) {
                const double tmp = A[k][j];
                A[k][j] = A[p][j];
                A[p][j] = tmp;
            }
            const double tmp = b[k];
            b[k] = b[p];
            b[p] = tmp;
        }
        for (int i = k + 1; i < n; ++i) {
            const double l = A[i][k] / A[k][k];
            for (int j = k; j < n; ++j) A[i][j] -= l * A[k][j];
            b[i] -= l * b[k];
        }
    }
    for (int k = n - 1; k >= 0; --k) {
        for (int j = k + 1; j < n; ++j) b[k] -= A[k][j] * b[j];
        b[k] /= A[k][k];
    }
    return 1;
}

/* The held contacts idx[0..n): their forces F and the plant's xdot. f is affine in F:
 * f = f0 + C F with f0 the plant at the held forces 0 and C = df/dF its contact columns (one
 * call of plant_columns), so the contact accelerations are vdot_a = f0[iv_a] + sum_b
 * C[iv_a][b] F_b and the holding forces solve B F = -f0[iv] (B_ab = C[iv_a][idx_b]). A
 * Karnopp force beyond +-Fs is clipped and the other held forces solved again with it fixed.
 * Stuck contacts are held exactly: their v and its integral do not move. A singular B gives
 * NaN rates (the step is rejected, or the run ends as DIVERGED). */
static void holding_forces(const loop_t *s, const double *y, double *uf, const int *idx, int n,
                           double *dy)
{
    double f0[NX], C[NX * NKA], B[NKA][NKA], A[NKA][NKA], F[NKA];
    double *force = uf + NU;
    plant_columns(y, uf, s->p, &s->constants, f0, C);
    for (int a = 0; a < n; ++a) { /* B, and A the copy solve_small works on */
        const int iv = kernel_contacts[idx[a]].velocity;
        for (int b = 0; b < n; ++b) A[a][b] = B[a][b] = C[iv * NK + idx[b]];
        F[a] = -f0[iv];
    }
    if (!solve_small(A, F, n))
        for (int a = 0; a < n; ++a) F[a] = NAN;
    /* The Karnopp force furthest beyond its +-Fs (by |F| / Fs, the first of equals) is
     * clipped and the forces of the contacts still held solved again under it, until every
     * held Karnopp force is within its band (sim/stick_slip.py's rule; at most n rounds). */
    int held[NKA], is_held[NKA], m = n;
    for (int a = 0; a < n; ++a) {
        held[a] = a;
        is_held[a] = 1;
    }
    for (;;) {
        int worst = -1;
        double worst_ratio = 1.0;
        for (int i = 0; i < m; ++i) {
            const int a = held[i];
            if (s->kind[idx[a]] != KERNEL_KIND_BAND) continue;
            const double ratio = fabs(F[a]) / s->fp[idx[a]][KERNEL_FP_FS];
            if (ratio > worst_ratio) {
                worst = i;
                worst_ratio = ratio;
            }
        }
        if (worst < 0) break;
        const int a = held[worst];
        const double limit = s->fp[idx[a]][KERNEL_FP_FS];
        F[a] = F[a] > 0.0 ? limit : -limit;
        is_held[a] = 0;
        for (int i = worst; i + 1 < m; ++i) held[i] = held[i + 1];
        if (--m == 0) break;
        double r[NKA];
        for (int i = 0; i < m; ++i) {
            r[i] = -f0[kernel_contacts[idx[held[i]]].velocity];
            for (int b = 0; b < n; ++b)
                if (!is_held[b]) r[i] -= B[held[i]][b] * F[b];
            for (int j = 0; j < m; ++j) A[i][j] = B[held[i]][held[j]];
        }
        if (!solve_small(A, r, m))
            for (int i = 0; i < m; ++i) r[i] = NAN;
        for (int i = 0; i < m; ++i) F[held[i]] = r[i];
    }
    for (int i = 0; i < NX; ++i) {
        dy[i] = f0[i];
        for (int b = 0; b < n; ++b) dy[i] += F[b] * C[i * NK + idx[b]];
    }
    for (int b = 0; b < n; ++b) {
        force[idx[b]] = F[b];
        if (s->kind[idx[b]] != KERNEL_KIND_STICKING) continue;
        const kernel_contact_t *c = &kernel_contacts[idx[b]];
        dy[c->velocity] = 0.0;
        if (c->position >= 0) dy[c->position] = 0.0;
    }
}

/* The closed loop's right-hand side ydot at y in the contacts' modes under disturbance d:
 * the command and the contact forces to u_out and F_out (may be NULL). Not counted.
 * model_all, kind_all: every contact's model and kind when all share one (s->model_all),
 * constants in closed_loop's copies, so that the friction force is inlined there without a
 * dispatch; model_all < 0: each contact's own (s->friction, s->kind). */
static ALWAYS_INLINE void right_hand_side(const loop_t *s, const int *mode, double d,
                                          const double *y, double *dy, double *u_out,
                                          double *F_out, int model_all, int kind_all)
{
    double uf[NU + NKA], zdot[NKA], command[NU];
    int idx[NKA], n_held = 0;
    double *F = uf + NU;
    input_forces(s, d, y, uf, u_out, KERNEL_COMPENSATED ? command : NULL);
    for (int i = 0; i < NK; ++i) {
        const int model = model_all >= 0 ? model_all : s->friction[i];
        const int kind = model_all >= 0 ? kind_all : s->kind[i];
        zdot[i] = 0.0;
        if (held_as(s, kind, mode, i, y)) {
            idx[n_held++] = i;
            F[i] = 0.0;
        } else {
            F[i] = moving_force_as(s, model, mode, i, y, &zdot[i]);
        }
    }
    if (n_held)
        holding_forces(s, y, uf, idx, n_held, dy);
    else
        plant_dynamics(y, uf, s->p, &s->constants, dy);
    for (int i = 0; i < NK; ++i) dy[NX + i] = zdot[i];
#if KERNEL_COMPENSATED
    COMPENSATORS[s->compensator].derivative(s->cp, y[IT], y, y + IW, command, &s->nominal,
                                            dy + IW);
    dy[IT] = 1.0;
#endif
    if (F_out) memcpy(F_out, F, sizeof(double) * NK);
}

/* right_hand_side, out of line: the evaluations outside the integrators' stages. */
static NOINLINE void evaluate(const loop_t *s, const int *mode, double d, const double *y,
                              double *dy, double *u_out, double *F_out)
{
    right_hand_side(s, mode, d, y, dy, u_out, F_out, -1, 0);
}

/* right_hand_side, counted as one of the integration (the integrators' stages): one copy per
 * friction model for contacts that all share it (one dispatch here instead of one per contact
 * inside: about 7 % of the time of a SIPC LuGre DOPRI5 run, bench/kernel_regression_bench.py),
 * the general one else. */
static void closed_loop(loop_t *s, const int *mode, double d, const double *y, double *dy,
                        double *u_out, double *F_out)
{
    s->n_rhs++;
#define CLOSED_LOOP_CASE(name, CODE, parameters, n_states, kind, ...)                          \
    case KERNEL_FRICTION_##CODE:                                                               \
        right_hand_side(s, mode, d, y, dy, u_out, F_out, KERNEL_FRICTION_##CODE,               \
                        KERNEL_KIND_##kind);                                                   \
        return;
    switch (s->model_all) {
        FRICTION_MODEL_LIST(CLOSED_LOOP_CASE)
    default:
        right_hand_side(s, mode, d, y, dy, u_out, F_out, -1, 0);
    }
#undef CLOSED_LOOP_CASE
}

/* loop_forces with a held contact: a whole evaluation (kept out of line, so that the common
 * case inlines into the output rows). */
static NOINLINE void held_loop_forces(const loop_t *s, const int *mode, double d, const double *y,
                             double *u, double *F)
{
    double dy[NY];
    evaluate(s, mode, d, y, dy, u, F);
}

/* Command and contact forces at y for an output row, without the plant dynamics unless a
 * held contact needs them for its force. */
static void loop_forces(const loop_t *s, const int *mode, double d, const double *y, double *u,
                        double *F)
{
    double uf[NU + NKA], zdot;
    for (int i = 0; s->n_holding && i < NK; ++i)
        if (held(s, mode, i, y)) {
            held_loop_forces(s, mode, d, y, u, F);
            return;
        }
    input_forces(s, d, y, uf, u, NULL);
    for (int i = 0; i < NK; ++i) F[i] = moving_force(s, mode, i, y, &zdot);
}

/* ----------------------------------------------------------------------------- Jacobian */

/* J = df/dy at y by central differences, increments eps^(1/3) max(|y_j|, 1e-3): errors of
 * order eps^(2/3) ~ 4e-11 relative (forward differences, sqrt(eps), left RODAS4 an error floor
 * near 1e-10 on the frictionless loop; this one sits below 1e-12). */
static void jacobian_differences(const loop_t *s, const int *mode, double d, const double *y,
                                 double J[NY][NY])
{
    double w[NY], fp[NY], fm[NY];
    memcpy(w, y, sizeof w);
    for (int j = 0; j < NY; ++j) {
        const double delta = 6.0554544523933395e-06 * fmax(1e-3, fabs(y[j])); /* eps^(1/3) */
        w[j] = y[j] + delta;
        evaluate(s, mode, d, w, fp, NULL, NULL);
        w[j] = y[j] - delta;
        evaluate(s, mode, d, w, fm, NULL, NULL);
        for (int i = 0; i < NY; ++i) J[i][j] = (fp[i] - fm[i]) / (2.0 * delta);
        w[j] = y[j];
    }
}

/* J = dydot/dy of closed_loop in the modes `mode`: u = sat(law(x)) + d, F_c = F_c(v_c, z_c),
 * xdot = f(x, u, p, F), so for i, j < NX
 *   J[i][j] = A[i][j] + sum_k Bu[i][k] du_k/dx_j + sum_c BF[i][c] dF_c/dv_c [j = iv_c],
 *   J[i][NX + c] = BF[i][c] dF_c/dz_c,  J[NX + c][iv_c] = dzdot_c/dv_c,
 *   J[NX + c][NX + c] = dzdot_c/dz_c,
 * with A, B = [Bu BF] the plant's Jacobians (plant_jacobian), du/dx the law's gradient (0 for
 * an input that saturates) and the friction models' derivatives. A held contact (its force an
 * implicit function of y) goes to jacobian_differences. */
static void jacobian(loop_t *s, const int *mode, double d, const double *y, double J[NY][NY])
{
    if (KERNEL_COMPENSATED) { /* the compensator's terms: by differences */
        jacobian_differences(s, mode, d, y, J);
        return;
    }
    for (int c = 0; c < NK; ++c)
        if (held(s, mode, c, y)) {
            jacobian_differences(s, mode, d, y, J);
            return;
        }
    double uf[NU + NKA], command[NU], G[NU * NX], A[NX * NX], B[NX * (NU + NKA)];
    double dF[NKA][4], zdot;
    input_forces(s, d, y, uf, NULL, command); /* before the limit: which inputs saturate */
    feedback_gradient(y, G);
    if (s->saturation > 0.0)
        for (int k = 0; k < NU; ++k)
            if (fabs(command[k]) > s->saturation)
                for (int j = 0; j < NX; ++j) G[k * NX + j] = 0.0;
    for (int c = 0; c < NK; ++c) {
        const double v = y[kernel_contacts[c].velocity];
        uf[NU + c] = moving_force(s, mode, c, y, &zdot);
        model_of(s, c)->derivatives(s->fp[c], mode[c], v, y[NX + c], dF[c]);
    }
    plant_jacobian(y, uf, s->p, &s->constants, A, B);
    for (int i = 0; i < NY; ++i)
        for (int j = 0; j < NY; ++j) J[i][j] = 0.0;
    for (int i = 0; i < NX; ++i) {
        const double *Bi = B + i * (NU + NK);
        for (int j = 0; j < NX; ++j) {
            double sum = A[i * NX + j];
            for (int k = 0; k < NU; ++k) sum += Bi[k] * G[k * NX + j];
            J[i][j] = sum;
        }
        for (int c = 0; c < NK; ++c) {
            J[i][kernel_contacts[c].velocity] += Bi[NU + c] * dF[c][0];
            J[i][NX + c] = Bi[NU + c] * dF[c][1];
        }
    }
    for (int c = 0; c < NK; ++c) {
        J[NX + c][kernel_contacts[c].velocity] = dF[c][2];
        J[NX + c][NX + c] = dF[c][3];
    }
}

#include "integrators.h"

/* Initial step of an adaptive method of order `order` (Hairer, Solving ODE I, sec. II.4,
 * "starting step size"). */
static double initial_step(loop_t *s, const int *mode, double d, const double *y,
                           const double *k1, double h_max, int order)
{
    double w[NY], f1[NY], dnf = 0.0, dny = 0.0, der2 = 0.0, h;
    for (int i = 0; i < NY; ++i) { /* the unused z contribute 0 */
        const double sk = s->atol + s->rtol * fabs(y[i]);
        dnf += (k1[i] / sk) * (k1[i] / sk);
        dny += (y[i] / sk) * (y[i] / sk);
    }
    h = (dnf <= 1e-10 || dny <= 1e-10) ? 1e-6 : 0.01 * sqrt(dny / dnf);
    h = fmin(h, h_max);
    for (int i = 0; i < NY; ++i) w[i] = y[i] + h * k1[i];
    closed_loop(s, mode, d, w, f1, NULL, NULL);
    for (int i = 0; i < NY; ++i) {
        const double sk = s->atol + s->rtol * fabs(y[i]);
        der2 += ((f1[i] - k1[i]) / sk) * ((f1[i] - k1[i]) / sk);
    }
    der2 = sqrt(der2) / h;
    const double der12 = fmax(der2, sqrt(dnf));
    const double h1 = der12 <= 1e-15 ? fmax(1e-6, h * 1e-3) : pow(0.01 / der12, 1.0 / order);
    return fmin(fmin(100.0 * h, h1), h_max);
}

/* ------------------------------------------------------------------------------- events */

/* Event ev: EV_FAIL (the failure predicate), or 1 + 3 c + EV_SLIP_END / EV_BREAK_FORWARD /
 * EV_BREAK_BACKWARD of contact c. */
enum { EV_SLIP_END, EV_BREAK_FORWARD, EV_BREAK_BACKWARD };
#define EV_FAIL 0
#define N_EVENTS (1 + 3 * NK)

/* The acceleration of sticking contact c at y if it slipped in direction dir (FORWARD or
 * BACKWARD) from rest: its velocity taken as 0, its force the slip force there (+-Fc, +-Fs: the
 * breakaway limit), the other contacts in their modes. The same evaluation the slip mode
 * integrates from, so a slip entered because dir * a > 0 gets under way. */
static double slip_acceleration(const loop_t *s, const int *mode, int c, int dir, double d,
                                const double *y)
{
    double at_rest[NY], dy[NY];
    int m[NKA];
    memcpy(at_rest, y, sizeof at_rest);
    memcpy(m, mode, sizeof m);
    const int iv = kernel_contacts[c].velocity;
    at_rest[iv] = 0.0;
    m[c] = dir;
    evaluate(s, m, d, at_rest, dy, NULL, NULL);
    return dy[iv];
}

/* Mode of sticking contact c at rest: slipping in direction dir iff its slip would accelerate
 * it that way (dir * slip_acceleration > 0, strict), else STUCK. Mathematically the rule of
 * sim/stick_slip.py (STUCK iff |F_req| < limit, else slip the way F_req pushes: the slip
 * acceleration at rest is |dvdot/dF| (F_req - dir limit)), but decided on the slip mode's own
 * right-hand side: a holding force solved to within rounding of the limit can no longer send
 * the contact into a slip whose acceleration is 0 or of the wrong sign, which ended at once,
 * was decided again the same way at the same instant and so on (a zero-time loop that ended
 * as CHATTERING). A contact at exactly the limit (acceleration 0 both ways) stays STUCK, as
 * in Modelica's friction element (breakaway only when the force exceeds the limit). */
static int at_rest_mode(const loop_t *s, int c, double d, const double *y)
{
    if (slip_acceleration(s, s->mode, c, FORWARD, d, y) > 0.0) return FORWARD;
    if (slip_acceleration(s, s->mode, c, BACKWARD, d, y) < 0.0) return BACKWARD;
    return STUCK;
}

/* Event functions, each negative inside the current modes and >= 0 once it has fired. A stuck
 * contact breaks away in direction dir when its slip acceleration in that direction turns
 * positive (strictly: 0, the force exactly at the limit, has not fired; at_rest_mode's rule),
 * i.e. when F_req crosses dir limit. */
static double event_value(const loop_t *s, int ev, const int *mode, double d, const double *y)
{
#if KERNEL_HAS_FAILURE
    if (ev == EV_FAIL) return failure_value(y);
#endif
    const int c = (ev - 1) / 3, kind = (ev - 1) % 3;
    if (kind == EV_SLIP_END) return -mode[c] * y[kernel_contacts[c].velocity];
    const int dir = kind == EV_BREAK_FORWARD ? FORWARD : BACKWARD;
    const double a = dir * slip_acceleration(s, mode, c, dir, d, y);
    return a > 0.0 ? a : a - TINY; /* a NaN stays NaN: it fires */
}

static int event_active(const loop_t *s, int ev, const int *mode)
{
    if (ev == EV_FAIL) return KERNEL_HAS_FAILURE;
    const int c = (ev - 1) / 3, kind = (ev - 1) % 3, k = s->kind[c];
    if (k == KERNEL_KIND_DYNAMIC) /* a velocity reversal, from a step that starts moving */
        return kind == EV_SLIP_END && mode[c] * s->y[kernel_contacts[c].velocity] > 0.0;
    if (k != KERNEL_KIND_STICKING) return 0;
    if (kind == EV_SLIP_END) return mode[c] != STUCK;
    return mode[c] == STUCK;
}

/* Earliest th in [0, 1] with event_value >= 0 on the dense output, given that it holds at
 * th = 1: Illinois regula falsi, bisecting every third iteration and each iterate at least
 * half the tolerance inside the bracket, to a bracket below 4 eps (1 + |t|) in time. Returns
 * the end of the final bracket (the fired side). */
static double locate(loop_t *s, int ev, const int *mode, double d, dense_t *q, double f_end)
{
    double y[NY];
    dense_eval(s, q, 0.0, y);
    double a = 0.0, fa = event_value(s, ev, mode, d, y), b = 1.0, fb = f_end;
    if (fa >= 0.0 && ev != EV_FAIL && (ev - 1) % 3 == EV_SLIP_END && fa == 0.0) {
        /* A slip that starts from rest (v = 0 at th = 0) and whose velocity is back at 0 by
         * the step's end: the end of slipping is where v returns, after it has got under way
         * (mode v > 0 from th = 2^-60 on, the start's slope being the slip's acceleration).
         * Bracket that return by doubling th from 2^-60; a slip that never gets under way
         * ends at th = 0. */
        double th = 8.673617379884035e-19, f;
        dense_eval(s, q, th, y);
        if ((f = event_value(s, ev, mode, d, y)) >= 0.0) return 0.0;
        a = th;
        fa = f;
        for (th *= 2.0; th < 1.0; th *= 2.0) {
            dense_eval(s, q, th, y);
            if ((f = event_value(s, ev, mode, d, y)) >= 0.0) {
                b = th;
                fb = f;
                break;
            }
            a = th;
            fa = f;
        }
    } else if (fa >= 0.0) {
        return 0.0;
    }
    const double tol = 4.0 * EPS * (1.0 + fabs(q->t0) + fabs(q->h)) / fabs(q->h);
    int side = 0;
    for (int it = 0; it < 200 && b - a > tol; ++it) {
        double c = (it % 3 == 2) ? 0.5 * (a + b) : (a * fb - b * fa) / (fb - fa);
        if (!(c > a && c < b)) c = 0.5 * (a + b);
        /* at least tol / 2 inside the bracket (the least step of Dekker's and Brent's methods):
         * an iterate that creeps up on the event from one side lands across it instead, which
         * ends the search (b - a <= tol), where creeping took up to 50 iterations */
        c = larger(a + 0.5 * tol, smaller(b - 0.5 * tol, c));
        dense_eval(s, q, c, y);
        const double fc = event_value(s, ev, mode, d, y);
        if (fc >= 0.0) {
            b = c;
            fb = fc;
            if (side == -1) fa *= 0.5;
            side = -1;
        } else {
            a = c;
            fa = fc;
            if (side == 1) fb *= 0.5;
            side = 1;
        }
    }
    return b;
}

/* ------------------------------------------------------------------------------- output */

typedef struct {
    double step;      /* > 0: grid; <= 0: every step */
    long k_next;      /* next grid index */
    long k_last;      /* last grid index <= t_final */
    double *t, *x, *u, *F;
    int *mode;
    long max, n;
    double t_written; /* time of the last row */
} output_t;

/* The mode as sim.stick_slip reports it: the automaton's for sticking models, else CONTINUOUS. */
static int reported_mode(const loop_t *s, const int *mode, int c)
{
    return s->kind[c] == KERNEL_KIND_STICKING ? mode[c] : CONTINUOUS;
}

static void write_row(const loop_t *s, output_t *o, const int *mode, double d, double t,
                      const double *y)
{
    if (o->n < o->max) {
        double u[NU] = {0.0}, F[NKA] = {0.0};
        if (o->u || o->F) loop_forces(s, mode, d, y, u, F);
        if (o->t) o->t[o->n] = t;
        if (o->x) memcpy(o->x + NY * o->n, y, sizeof(double) * NY);
        if (o->u) memcpy(o->u + NU * o->n, u, sizeof(double) * NU);
        if (o->F) memcpy(o->F + NK * o->n, F, sizeof(double) * NK);
        if (o->mode)
            for (int c = 0; c < NK; ++c) o->mode[NK * o->n + c] = reported_mode(s, mode, c);
    }
    o->n++;
    o->t_written = t;
}

/* Rows for the grid times in (q->t0, t1] of one step. */
static void write_step(loop_t *s, output_t *o, const int *mode, double d, dense_t *q, double t1,
                       const double *y1)
{
    if (o == NULL) return;
    if (o->step <= 0.0) {
        write_row(s, o, mode, d, t1, y1);
        return;
    }
    double y[NY];
    while (o->k_next <= o->k_last) {
        const double tk = (double)o->k_next * o->step;
        if (tk > t1 + 1e-9 * o->step) break;
        if (tk >= t1) {
            write_row(s, o, mode, d, tk, y1);
        } else {
            dense_eval(s, q, (tk - q->t0) / q->h, y);
            write_row(s, o, mode, d, tk, y);
        }
        o->k_next++;
    }
}

/* ------------------------------------------------------------------------------ driver */

/* A dynamic contact's velocity reversal: v := 0, the sign of |v| flips; not a mode switch. */
static void record_reversal(loop_t *s, int c, int new_mode)
{
    s->y[kernel_contacts[c].velocity] = 0.0;
    s->mode[c] = new_mode;
    s->k1_valid = 0;
    s->n_switches++;
}

/* A sticking contact switches, at rest; CHATTER_EVENTS of them within CHATTER_WINDOW end the
 * run. */
static void record_switch(loop_t *s, int c, int new_mode)
{
    s->y[kernel_contacts[c].velocity] = 0.0; /* at rest: exactly */
    s->mode[c] = new_mode;
    s->k1_valid = 0;
    s->switch_times[s->n_switches % KERNEL_CHATTER_EVENTS] = s->t;
    s->n_switches++;
    if (s->n_switches >= KERNEL_CHATTER_EVENTS) {
        const double first = s->switch_times[s->n_switches % KERNEL_CHATTER_EVENTS];
        if (s->t - first <= KERNEL_CHATTER_WINDOW) s->status = KERNEL_CHATTERING;
    }
}

static void update_outputs(loop_t *s)
{
    double F[NKA] = {0.0};
    loop_forces(s, s->mode, s->d, s->y, s->u, F);
    memcpy(s->F, F, sizeof s->F);
}

/* Every state finite and within the run's bound (NaN fails the test). */
static int within_bound(const loop_t *s, const double *y)
{
    for (int i = 0; i < NY; ++i)
        if (!(fabs(y[i]) <= s->bound)) return 0;
    return 1;
}

/* Next time after t where d(t) jumps, or t_stop. */
static double segment_end(const loop_t *s, double t, double t_stop)
{
    double end = t_stop;
    for (int i = 0; i < 2; ++i)
        if (s->pulse[2] != 0.0 && s->pulse[i] > t && s->pulse[i] < end) end = s->pulse[i];
    return end;
}

/* Largest bristle relaxation rate of the dynamic contacts at y (0 without). */
static double bristle_rate(const loop_t *s, const double *y)
{
    double rate = 0.0;
    for (int c = 0; c < NK; ++c) {
        const kernel_friction_model_t *m = model_of(s, c);
        if (m->kind != KERNEL_KIND_DYNAMIC) continue;
        const double r = m->bristle_rate(s->fp[c], y[kernel_contacts[c].velocity]);
        if (r > rate) rate = r;
    }
    return rate;
}

/* The stuck contacts re-decided at rest under the current input (at a breakpoint). */
static void redecide_stuck(loop_t *s)
{
    for (int c = 0; c < NK && s->status == KERNEL_OK; ++c) {
        if (s->kind[c] != KERNEL_KIND_STICKING || s->mode[c] != STUCK) continue;
        const int m = at_rest_mode(s, c, s->d, s->y);
        if (m != STUCK) record_switch(s, c, m);
    }
}

/* Integrate s up to t_stop (see the header); rows to o if not NULL. */
static int integrate(loop_t *s, double t_stop, output_t *o)
{
    double y1[NY], k7[NY];
    dense_t q;
    const method_t *method = &METHODS[s->method];
    if (s->status == KERNEL_OK && !within_bound(s, s->y)) s->status = KERNEL_DIVERGED;
    while (s->status == KERNEL_OK && s->t < t_stop) {
        if (s->n_steps + s->n_rejected >= s->max_steps) {
            s->status = KERNEL_MAX_STEPS;
            break;
        }
        const double t = s->t;
        const double d = disturbance_at(s, t);
        if (d != s->d) { /* a breakpoint of the pulse: the input jumped */
            s->d = d;
            redecide_stuck(s);
            if (s->status != KERNEL_OK) break;
        }
        if (!s->k1_valid || s->k1_d != d) {
            closed_loop(s, s->mode, d, s->y, s->k1, NULL, NULL);
            s->k1_valid = 1;
            s->k1_d = d;
        }
        for (int c = 0; c < NK; ++c) {
            const int iv = kernel_contacts[c].velocity;
            if (s->kind[c] == KERNEL_KIND_DYNAMIC && s->y[iv] == 0.0)
                /* At v = 0 both signs of |v| give the same ydot: move the way it accelerates. */
                s->mode[c] = s->k1[iv] >= 0.0 ? FORWARD : BACKWARD;
        }
        const int *mode = s->mode;
        const double end = segment_end(s, t, t_stop);
        double h = s->h;
        if (method->adaptive && h <= 0.0)
            h = initial_step(s, mode, d, s->y, s->k1, s->h_max, method->order);
        if (s->method == KERNEL_DOP853 && s->n_dynamic) {
            /* DOP853's 7th-order interpolant loses accuracy on the stiff bristle mode long
             * before its step ends do (3e-6 on a 10 ms grid at rtol 1e-7 while the step ends
             * err 7e-9, docs/benchmarks.md): h rate <= DOP853_STIFF_CAP, rate the bristle
             * relaxation rate at the step's start (DOP853's real stability interval reaches
             * about 6). */
            const double rate = bristle_rate(s, s->y);
            if (rate * h > DOP853_STIFF_CAP) h = DOP853_STIFF_CAP / rate;
        }
        if (method->adaptive && !(h > 10.0 * EPS * fabs(t))) {
            /* Hairer's test (0.1 h <= |t| uround: the clock cannot resolve the step), which
             * also stops h = 0 or NaN: a starting step of 0 (a pulse of 1e300 N overflows the
             * derivative norm) was accepted as a step of no length and asked for again, for
             * ever, since a step that does not advance t is not counted in the budget. */
            s->status = KERNEL_STEP_TOO_SMALL;
            break;
        }
        int last = 0;
        if (t + h * (1.0 + 1e-6) >= end) {
            h = end - t;
            last = 1;
        }
        const double err = method_step(s, mode, d, t, h, y1, k7, &q);
        if (method->adaptive) {
            /* err^a as exp(a log err): one log and one exp a step instead of two pows (the exp of
             * err^exponent only where it is used: a rejection, or a method without beta). */
            const double log_err = log(err);
            if (!(err <= 1.0)) {
                const double shrink =
                    (err == err) ? smaller(method->fac_max, exp(method->exponent * log_err) / 0.9)
                                 : 10.0;
                s->h = h / shrink;
                s->n_rejected++;
                s->rejected_last = 1;
                if (s->h < 16.0 * EPS * larger(1.0, fabs(t))) s->status = KERNEL_STEP_TOO_SMALL;
                continue;
            }
            double fac = method->beta > 0.0
                             ? exp(method->exponent * log_err - method->beta * s->log_err_old)
                             : exp(method->exponent * log_err);
            fac = larger(method->fac_min, smaller(method->fac_max, fac / 0.9));
            double h_new = smaller(h / fac, s->h_max);
            if (s->rejected_last) h_new = smaller(h_new, h);
            s->rejected_last = 0;
            s->log_err_old = larger(log_err, log(1e-4));
            if (!last || h_new < s->h) s->h = h_new; /* a step cut by a breakpoint keeps h */
        }
        double t1 = last ? end : t + h;
        if (!within_bound(s, y1)) {
            s->status = KERNEL_DIVERGED;
            break;
        }
        /* Events: the earliest one that fired in (t, t1]. */
        int fired = -1;
        double th_min = 2.0;
        for (int ev = 0; ev < N_EVENTS; ++ev) {
            if (!event_active(s, ev, mode)) continue;
            const double f_end = event_value(s, ev, mode, d, y1);
            if (f_end < 0.0) continue;
            const double th = locate(s, ev, mode, d, &q, f_end);
            if (th < th_min) {
                th_min = th;
                fired = ev;
            }
        }
        if (fired >= 0) {
            const double h_ev = th_min * h;
            if (h_ev > 0.0) { /* redo the step up to the event */
                method_step(s, mode, d, t, h_ev, y1, k7, &q);
                t1 = t + h_ev;
            } else {
                memcpy(y1, s->y, sizeof y1);
                memcpy(k7, s->k1, sizeof k7);
                t1 = t;
            }
        }
        if (t1 > t) {
            s->n_steps++;
            write_step(s, o, mode, d, &q, t1, y1);
        }
        s->t = t1;
        memcpy(s->y, y1, sizeof y1);
        memcpy(s->k1, k7, sizeof k7);
        int reversed = -1; /* the dynamic contact whose reversal was located */
        if (fired == EV_FAIL) {
            s->status = KERNEL_FELL;
            s->t_fall = t1;
        } else if (fired > 0) {
            const int c = (fired - 1) / 3, kind = (fired - 1) % 3;
            if (s->kind[c] == KERNEL_KIND_DYNAMIC) {
                record_reversal(s, c, -s->mode[c]);
                reversed = c;
            } else {
                /* At rest: the next mode decided on the state the (redone) step reached. A
                 * breakaway located on the dense output need not hold at that step's end
                 * (the slip acceleration within rounding of 0): then the contact stays STUCK
                 * and the event is located again from there, rather than slipping into an
                 * acceleration of the wrong sign and sticking again at the same instant. */
                const int m = at_rest_mode(s, c, d, s->y);
                if (kind == EV_SLIP_END || m != STUCK) record_switch(s, c, m);
            }
        }
        if (fired != EV_FAIL)
            for (int c = 0; c < NK; ++c) {
                if (c == reversed || s->kind[c] != KERNEL_KIND_DYNAMIC) continue;
                if (s->mode[c] * s->y[kernel_contacts[c].velocity] < 0.0) {
                    /* reversed within a step that started at rest: follow the velocity */
                    s->mode[c] = -s->mode[c];
                    s->k1_valid = 0;
                    s->n_switches++;
                }
            }
    }
    update_outputs(s);
    return s->status;
}

/* -------------------------------------------------------------------------- interface */

const int kernel_dimensions[KERNEL_N_DIMENSIONS] = {
    NX, NU, NP, NK, NY, KERNEL_HAS_FAILURE, KERNEL_N_FRICTION, KERNEL_N_FP, KERNEL_N_METHODS, NC,
    KERNEL_COMPENSATED,
};

/* A compensator's block: its code, input and measured state in range, its states NC. */
static int valid_compensator(const double *cp)
{
    if (cp == NULL || !KERNEL_COMPENSATED) return cp == NULL && !KERNEL_COMPENSATED;
    const double code = cp[CP_CODE], input = cp[CP_INPUT], state = cp[CP_STATE];
    if (!(code >= 1.0 && code < N_COMPENSATORS && input >= 0.0 && input < NU && state >= 0.0 &&
          state < NX))
        return 0;
    return COMPENSATORS[(int)code].n_states(cp) == NC;
}

static int finite_array(const double *v, int n)
{
    for (int i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* Plant parameters finite and of their declared signs. */
static int valid_parameters(const double *p)
{
    for (int i = 0; i < NP; ++i) {
        if (!isfinite(p[i])) return 0;
        if (PARAMETER_SIGN[i] == 1 && !(p[i] > 0.0)) return 0;
        if (PARAMETER_SIGN[i] == 2 && !(p[i] >= 0.0)) return 0;
    }
    return 1;
}

/* The failure predicate holds at the state: the run has fallen before it starts. */
static int failed_at(const double *y)
{
#if KERNEL_HAS_FAILURE
    return failure_value(y) >= 0.0;
#else
    (void)y;
    return 0;
#endif
}

int kernel_init(kernel_t *s, const double *y0, const double *plant_p, const int *friction,
                const double *friction_p, const double *disturbance, int disturbance_input,
                double saturation, const double *compensator_p, int method, double rtol,
                double atol, double h)
{
    if (s == NULL) return KERNEL_BAD_INPUT;
    memset(s, 0, sizeof *s);
    s->status = KERNEL_BAD_INPUT;
    if (y0 == NULL || !finite_array(y0, NY)) return s->status;
    if (NP > 0 && (plant_p == NULL || !valid_parameters(plant_p))) return s->status;
    if (NK > 0 && (friction == NULL || friction_p == NULL)) return s->status;
    for (int c = 0; c < NK; ++c) {
        if (friction[c] < 0 || friction[c] >= KERNEL_N_FRICTION) return s->status;
        if (!kernel_friction_models[friction[c]].valid(friction_p + KERNEL_N_FP * c))
            return s->status;
    }
    if (disturbance != NULL &&
        (!finite_array(disturbance, 3) || disturbance[0] < 0.0 || !(disturbance[1] > disturbance[0])))
        return s->status;
    if (disturbance_input < 0 || disturbance_input >= NU) return s->status;
    if (isnan(saturation) || !valid_compensator(compensator_p)) return s->status;
    if (method == KERNEL_RK4) {
        if (!(h > 0.0 && isfinite(h))) return s->status;
    } else if (method == KERNEL_DOPRI5 || method == KERNEL_DOP853 || method == KERNEL_RODAS4) {
        if (!(rtol >= KERNEL_RTOL_MIN && rtol <= KERNEL_RTOL_MAX && atol >= KERNEL_ATOL_MIN &&
              atol <= KERNEL_ATOL_MAX) || isnan(h))
            return s->status;
    } else {
        return s->status;
    }
    if (NP > 0) memcpy(s->p, plant_p, sizeof(double) * NP);
    plant_constants(s->p, &s->constants);
    for (int c = 0; c < NK; ++c) {
        s->friction[c] = friction[c];
        memcpy(s->fp[c], friction_p + KERNEL_N_FP * c, sizeof(double) * KERNEL_N_FP);
        s->fp[c][KERNEL_N_FP] = 1.0 / s->fp[c][KERNEL_FP_VS]; /* friction.h's FP_INV_VS */
    }
    if (disturbance != NULL) memcpy(s->pulse, disturbance, sizeof s->pulse);
    s->disturbance_input = disturbance_input;
    if (compensator_p != NULL) {
        s->cp = compensator_p;
        s->compensator = (int)compensator_p[CP_CODE];
        s->comp_input = (int)compensator_p[CP_INPUT];
        const int at = COMPENSATORS[s->compensator].nominal_at;
        if (at >= 0) plant_constants(compensator_p + at, &s->nominal);
    }
    s->saturation = isfinite(saturation) ? saturation : 0.0;
    s->method = method;
    s->rtol = rtol;
    s->atol = atol;
    s->h = method == KERNEL_RK4 ? h : 0.0;
    s->h_max = (method != KERNEL_RK4 && h > 0.0) ? h : INFINITY;
    s->max_steps = KERNEL_MAX_STEPS_DEFAULT;
    s->bound = KERNEL_BOUND;
    s->t = 0.0;
    memcpy(s->y, y0, sizeof s->y);
    /* the error norm's components beyond x: not the static contacts' z (0 throughout) nor the
     * clock */
    s->ne = NX;
    s->model_all = NK > 0 ? s->friction[0] : -1;
    for (int c = 0; c < NK; ++c) {
        const int kind = s->kind[c] = model_of(s, c)->kind;
        if (s->friction[c] != s->model_all) s->model_all = -1;
        if (kind == KERNEL_KIND_DYNAMIC) {
            s->n_dynamic++;
            s->err_extra[s->ne++ - NX] = NX + c;
        } else {
            s->y[NX + c] = 0.0; /* no internal state: it stays 0 */
        }
        if (kind == KERNEL_KIND_STICKING || kind == KERNEL_KIND_BAND) s->n_holding++;
    }
    for (int i = 0; i < NC; ++i) s->err_extra[s->ne++ - NX] = IW + i;
    s->t_fall = -1.0;
    s->log_err_old = log(1e-4);
    s->d = disturbance_at(s, 0.0);
    s->status = KERNEL_OK;
    for (int c = 0; c < NK; ++c) {
        const int kind = s->kind[c];
        const double v = s->y[kernel_contacts[c].velocity];
        if (kind == KERNEL_KIND_STICKING)
            s->mode[c] = v > 0.0 ? FORWARD : v < 0.0 ? BACKWARD : STUCK; /* decided below */
        else if (kind == KERNEL_KIND_DYNAMIC)
            s->mode[c] = v < 0.0 ? BACKWARD : FORWARD; /* at rest: set by the first step */
        else
            s->mode[c] = CONTINUOUS;
    }
    for (int c = 0; c < NK; ++c) /* the contacts at rest, in order */
        if (s->kind[c] == KERNEL_KIND_STICKING && s->y[kernel_contacts[c].velocity] == 0.0)
            s->mode[c] = at_rest_mode(s, c, s->d, s->y);
    if (!within_bound(s, s->y)) {
        s->status = KERNEL_DIVERGED; /* nothing to integrate: the forces there stay 0 */
        return s->status;
    }
    if (failed_at(s->y)) {
        s->status = KERNEL_FELL;
        s->t_fall = 0.0;
    }
    update_outputs(s);
    return s->status;
}

int kernel_step(kernel_t *s, double dt)
{
    if (s == NULL) return KERNEL_BAD_INPUT;
    if (s->status != KERNEL_OK) return s->status;
    if (!(dt > 0.0 && isfinite(dt))) return KERNEL_BAD_INPUT;
    return integrate(s, s->t + dt, NULL);
}

int kernel_simulate(const double *y0, const double *plant_p, const int *friction,
                    const double *friction_p, const double *disturbance, int disturbance_input,
                    double saturation, const double *compensator_p, double t_final,
                    int method, double rtol, double atol,
                    double h, double bound, double out_step, double *out_t, double *out_x,
                    double *out_u, double *out_F, int *out_mode, int max_out, int *n_out,
                    double *t_end, double *y_end, long *counts)
{
    kernel_t s;
    output_t o;
    int status = kernel_init(&s, y0, plant_p, friction, friction_p, disturbance,
                             disturbance_input, saturation, compensator_p, method, rtol, atol, h);
    if (n_out) *n_out = 0;
    if (status == KERNEL_BAD_INPUT || !(t_final > 0.0 && isfinite(t_final)) || isnan(out_step)
        || max_out < 0 || !(bound > 0.0))
        return KERNEL_BAD_INPUT;
    /* the grid's last index, cast only once it is known to fit (1e9 rows at most) */
    if (out_step > 0.0 && !(t_final / out_step <= KERNEL_MAX_GRID)) return KERNEL_BAD_INPUT;
    s.bound = bound;
    if (!within_bound(&s, s.y)) {
        s.status = status = KERNEL_DIVERGED;
    } else if (status == KERNEL_DIVERGED) { /* init judged y0 by the default bound */
        s.status = status = KERNEL_OK;
        if (failed_at(s.y)) {
            s.status = status = KERNEL_FELL;
            s.t_fall = 0.0;
        }
        update_outputs(&s);
    }
    o.step = out_step;
    o.k_next = 0;
    o.k_last = out_step > 0.0 ? (long)floor(t_final / out_step + 1e-9) : 0;
    o.t = out_t;
    o.x = out_x;
    o.u = out_u;
    o.F = out_F;
    o.mode = out_mode;
    o.max = max_out;
    o.n = 0;
    write_row(&s, &o, s.mode, s.d, 0.0, s.y);
    if (out_step > 0.0) o.k_next = 1;
    status = integrate(&s, t_final, &o);
    if (s.t > o.t_written) write_row(&s, &o, s.mode, s.d, s.t, s.y);
    if (n_out) *n_out = o.n < 2147483647L ? (int)o.n : 2147483647;
    if (t_end) *t_end = s.t;
    if (y_end) memcpy(y_end, s.y, sizeof s.y);
    if (counts) {
        counts[KERNEL_COUNT_STEPS] = s.n_steps;
        counts[KERNEL_COUNT_REJECTED] = s.n_rejected;
        counts[KERNEL_COUNT_RHS] = s.n_rhs;
        counts[KERNEL_COUNT_SWITCHES] = s.n_switches;
        counts[KERNEL_COUNT_DENSE] = s.n_dense;
    }
    return status;
}

int kernel_linearize(const double *y, const double *plant_p, const int *friction,
                     const double *friction_p, double saturation, const int *mode, double d,
                     int disturbance_input, double *ydot, double *J)
{
    kernel_t s;
    const int status =
        kernel_init(&s, y, plant_p, friction, friction_p, NULL, disturbance_input, saturation,
                    NULL, KERNEL_DOPRI5, KERNEL_RTOL_MAX, KERNEL_ATOL_MAX, 0.0);
    if (status == KERNEL_BAD_INPUT || ydot == NULL || !isfinite(d)) return KERNEL_BAD_INPUT;
    if (NK > 0 && mode == NULL) return KERNEL_BAD_INPUT;
    int m[NKA];
    for (int c = 0; c < NK; ++c) {
        const int kind = s.kind[c];
        m[c] = mode[c];
        if (kind == KERNEL_KIND_FREE || kind == KERNEL_KIND_BAND) {
            m[c] = CONTINUOUS;
        } else if (!(m[c] == FORWARD || m[c] == BACKWARD ||
                     (kind == KERNEL_KIND_STICKING && m[c] == STUCK))) {
            return KERNEL_BAD_INPUT;
        }
    }
    memcpy(s.y, y, sizeof s.y); /* z as given, also for static models */
    evaluate(&s, m, d, s.y, ydot, NULL, NULL);
    if (J != NULL) {
        double M[NY][NY];
        jacobian(&s, m, d, s.y, M);
        memcpy(J, M, sizeof M);
        if (!finite_array(J, NY * NY)) return KERNEL_NOT_FINITE;
    }
    return finite_array(ydot, NY) ? KERNEL_OK : KERNEL_NOT_FINITE;
}

void kernel_compensator_signals(const double *compensator_p, const double *rows, int n,
                                double *force, double *measured, double *command)
{
#if KERNEL_COMPENSATED
    const compensator_t *k = &COMPENSATORS[(int)compensator_p[CP_CODE]];
    for (int i = 0; i < n; ++i) {
        const double *y = rows + (size_t)NY * (size_t)i;
        double *seen = measured + (size_t)NX * (size_t)i;
        k->measurement(compensator_p, y[IT], y, y + IW, seen);
        feedback_law(seen, command + (size_t)NU * (size_t)i);
        force[i] = k->force(compensator_p, y[IT], y, y + IW);
    }
#else
    (void)compensator_p, (void)rows, (void)n, (void)force, (void)measured, (void)command;
#endif
}
