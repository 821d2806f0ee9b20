/* sipc_noc3_closed_loop: closed-loop simulation kernel (see sipc_noc3_closed_loop.h for the model, the
 * methods and the interface).
 *
 * generator:    synth.emit.closed_loop.closed_loop_c
 * versions:     hjb-synth 0.1.0, sympy 1.14.0, casadi 3.8.2, numpy 2.4.6, scipy 1.17.1
 * controller:   sipc_noc3 (degree 3, albrekht)
 * design plant: sipc (M1 = 0.815, M2 = 0.21, l = 0.305, g = 9.81)
 * plant:        sipc, eq. (1), friction F entering as u - F on the cart
 * states:       y = [X, theta, Xdot, thetadot, z]
 */
#include "sipc_noc3_closed_loop.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#define NY SIPC_NOC3_CLOSED_LOOP_NY
#define NX 4              /* plant states */
#define IX 0              /* cart position X */
#define ITH 1             /* pendulum angle theta */
#define IV 2              /* cart velocity Xdot: the slider */
#define IZ 4              /* LuGre bristle deflection z */
#define HALF_PI 1.5707963267948966
#define DOP853_STIFF_CAP 2.0 /* largest h * (bristle relaxation rate) of a DOP853 step, LuGre */
#define EPS 2.220446049250313e-16

#define FRICTION_NONE SIPC_NOC3_CLOSED_LOOP_FRICTION_NONE
#define FRICTION_CLASSIC SIPC_NOC3_CLOSED_LOOP_FRICTION_CLASSIC
#define FRICTION_EXPONENTIAL SIPC_NOC3_CLOSED_LOOP_FRICTION_EXPONENTIAL
#define FRICTION_LUGRE SIPC_NOC3_CLOSED_LOOP_FRICTION_LUGRE
#define BACKWARD SIPC_NOC3_CLOSED_LOOP_BACKWARD
#define STUCK SIPC_NOC3_CLOSED_LOOP_STUCK
#define FORWARD SIPC_NOC3_CLOSED_LOOP_FORWARD
#define CONTINUOUS SIPC_NOC3_CLOSED_LOOP_CONTINUOUS
#define FC fp[SIPC_NOC3_CLOSED_LOOP_FP_FC]
#define FS fp[SIPC_NOC3_CLOSED_LOOP_FP_FS]
#define VS fp[SIPC_NOC3_CLOSED_LOOP_FP_VS]
#define FV fp[SIPC_NOC3_CLOSED_LOOP_FP_FV]
#define SIGMA0 fp[SIPC_NOC3_CLOSED_LOOP_FP_SIGMA0]
#define SIGMA1 fp[SIPC_NOC3_CLOSED_LOOP_FP_SIGMA1]

typedef sipc_noc3_closed_loop_t loop_t;

/* max and min of the step control and error norms: fmax and fmin without their NaN rules, so
 * the compiler emits one instruction instead of a libm call (a NaN error norm is rejected
 * either way). */
static double larger(double a, double b) { return a > b ? a : b; }
static double smaller(double a, double b) { return a < b ? a : b; }

/* ------------------------------------------------------------------ plant and controller */

/* plant_dynamics, as generated for sipc_dynamics: plant dynamics xdot = f(x, u, p).
 *
 * generator:  synth.emit.c.dynamics_c
 * versions:   hjb-synth 0.1.0, sympy 1.14.0, casadi 3.8.2, numpy 2.4.6, scipy 1.17.1
 * plant:      sipc
 * states:     x = [X, theta, Xdot, thetadot]
 * inputs:     u = [u]
 * parameters: p[0] = M1 (default 0.815), p[1] = M2 (default 0.21), p[2] = l (default 0.305), p[3] = g (default 9.81)
 */

static void plant_dynamics(const double *x, const double *u, const double *p, double *xdot)
{
    const double theta = x[1];
    const double Xdot = x[2];
    const double thetadot = x[3];
    const double u_ = u[0];
    const double M1 = p[0];
    const double M2 = p[1];
    const double l = p[2];
    const double g = p[3];

    const double inv_l = 1.0/l;
    const double t0 = sin(theta);
    const double t1 = 3*M2;
    const double t2 = 1.0/(4*M1 + M2 + pow(t0, 2)*t1);
    const double t3 = cos(theta);
    const double t4 = g*t0;
    const double t5 = M2*l*t0*pow(thetadot, 2);

    xdot[0] = Xdot;  /* dX/dt */
    xdot[1] = thetadot;  /* dtheta/dt */
    xdot[2] = t2*(-t1*t3*t4 + 4*t5 + 4*u_);  /* dXdot/dt */
    xdot[3] = 3*inv_l*t2*(-t3*(t5 + u_) + t4*(M1 + M2));  /* dthetadot/dt */
}

/* plant_jacobian, as generated for sipc_dynamics_jacobian: Jacobians A = df/dx, B = df/du of the plant dynamics xdot = f(x, u, p).
 *
 * generator:  synth.emit.c.dynamics_jacobian_c
 * versions:   hjb-synth 0.1.0, sympy 1.14.0, casadi 3.8.2, numpy 2.4.6, scipy 1.17.1
 * plant:      sipc
 * states:     x = [X, theta, Xdot, thetadot]
 * inputs:     u = [u]
 * parameters: p[0] = M1 (default 0.815), p[1] = M2 (default 0.21), p[2] = l (default 0.305), p[3] = g (default 9.81)
 */

static void plant_jacobian(const double *x, const double *u, const double *p, double *A, double *B)
{
    const double theta = x[1];
    const double thetadot = x[3];
    const double u_ = u[0];
    const double M1 = p[0];
    const double M2 = p[1];
    const double l = p[2];
    const double g = p[3];

    const double inv_l = 1.0/l;
    const double t0 = sin(theta);
    const double t1 = 3*M2;
    const double t2 = 4*M1 + M2 + pow(t0, 2)*t1;
    const double t3 = 1.0/t2;
    const double t4 = cos(theta);
    const double t5 = pow(thetadot, 2);
    const double t6 = pow(t4, 2);
    const double t7 = g*t1;
    const double t8 = pow(t2, -2);
    const double t9 = M2*t0;
    const double t10 = l*t5;
    const double t11 = t10*t9;
    const double t12 = 6*t4*t9;
    const double t13 = t3*thetadot;
    const double t14 = g*(M1 + M2);
    const double t15 = t11 + u_;

    A[0] = 0;
    A[1] = 0;
    A[2] = 1;
    A[3] = 0;
    A[4] = 0;
    A[5] = 0;
    A[6] = 0;
    A[7] = 1;
    A[8] = 0;
    A[9] = -t12*t8*(-t0*t4*t7 + 4*t11 + 4*u_) + t3*(4*M2*l*t4*t5 - t7*(2*t6 - 1));
    A[10] = 0;
    A[11] = 8*l*t13*t9;
    A[12] = 0;
    A[13] = 3*inv_l*t3*(-M2*t10*t6 + t0*t15 + t14*t4) - 18*inv_l*t4*t8*t9*(t0*t14 - t15*t4);
    A[14] = 0;
    A[15] = -t12*t13;
    B[0] = 0;
    B[1] = 0;
    B[2] = 4*t3;
    B[3] = -3*inv_l*t3*t4;
}

/* feedback_law, as generated for sipc_noc3: polynomial state feedback u = u(x), degree 3.
 *
 * generator:  synth.emit.c.controller_c
 * versions:   hjb-synth 0.1.0, sympy 1.14.0, casadi 3.8.2, numpy 2.4.6, scipy 1.17.1
 * plant:      sipc
 * states:     x = [X, theta, Xdot, thetadot]
 * inputs:     u = [u]
 * parameters: M1 = 0.815, M2 = 0.21, l = 0.305, g = 9.81
 * Q:          [1.0, 0.0, 0.0, 0.0; 0.0, 1.0, 0.0, 0.0; 0.0, 0.0, 1.0, 0.0; 0.0, 0.0, 0.0, 1.0]
 * R:          [1.0]
 * degree:     3
 * method:     albrekht
 * cost:       J = integral of x'Qx + u'Ru dt (no 1/2)
 *
 * Control law (coefficients rounded here, exact below):
 *   u = 1*X + 27.5618*theta + 2.13755*Xdot + 5.37761*thetadot - 0.00564666*X^2*theta
 *       + 0.0354266*X*theta^2 + 10.2222*theta^3 - 0.000258224*X^2*Xdot - 0.0238201*X*theta*Xdot
 *       + 0.111163*theta^2*Xdot - 0.00117484*X*Xdot^2 - 0.0259818*theta*Xdot^2
 *       - 0.00134378*Xdot^3 - 0.000864163*X^2*thetadot + 0.112883*X*theta*thetadot
 *       + 5.62752*theta^2*thetadot - 0.00393193*X*Xdot*thetadot + 0.206953*theta*Xdot*thetadot
 *       - 0.00458789*Xdot^2*thetadot + 2.57727e-05*X*thetadot^2 + 0.67485*theta*thetadot^2
 *       - 0.00130094*Xdot*thetadot^2 + 0.0154194*thetadot^3
 */

static void feedback_law(const double *x, double *u)
{
    const double X = x[0];
    const double theta = x[1];
    const double Xdot = x[2];
    const double thetadot = x[3];

    /* degree-2 monomials */
    const double m_X2 = X * X;  /* X^2 */
    const double m_X_theta = X * theta;  /* X*theta */
    const double m_theta2 = theta * theta;  /* theta^2 */
    const double m_X_Xdot = X * Xdot;  /* X*Xdot */
    const double m_theta_Xdot = theta * Xdot;  /* theta*Xdot */
    const double m_Xdot2 = Xdot * Xdot;  /* Xdot^2 */
    const double m_X_thetadot = X * thetadot;  /* X*thetadot */
    const double m_theta_thetadot = theta * thetadot;  /* theta*thetadot */
    const double m_Xdot_thetadot = Xdot * thetadot;  /* Xdot*thetadot */
    const double m_thetadot2 = thetadot * thetadot;  /* thetadot^2 */

    /* degree-3 monomials */
    const double m_X2_theta = m_X2 * theta;  /* X^2*theta */
    const double m_X_theta2 = m_X_theta * theta;  /* X*theta^2 */
    const double m_theta3 = m_theta2 * theta;  /* theta^3 */
    const double m_X2_Xdot = m_X2 * Xdot;  /* X^2*Xdot */
    const double m_X_theta_Xdot = m_X_theta * Xdot;  /* X*theta*Xdot */
    const double m_theta2_Xdot = m_theta2 * Xdot;  /* theta^2*Xdot */
    const double m_X_Xdot2 = m_X_Xdot * Xdot;  /* X*Xdot^2 */
    const double m_theta_Xdot2 = m_theta_Xdot * Xdot;  /* theta*Xdot^2 */
    const double m_Xdot3 = m_Xdot2 * Xdot;  /* Xdot^3 */
    const double m_X2_thetadot = m_X2 * thetadot;  /* X^2*thetadot */
    const double m_X_theta_thetadot = m_X_theta * thetadot;  /* X*theta*thetadot */
    const double m_theta2_thetadot = m_theta2 * thetadot;  /* theta^2*thetadot */
    const double m_X_Xdot_thetadot = m_X_Xdot * thetadot;  /* X*Xdot*thetadot */
    const double m_theta_Xdot_thetadot = m_theta_Xdot * thetadot;  /* theta*Xdot*thetadot */
    const double m_Xdot2_thetadot = m_Xdot2 * thetadot;  /* Xdot^2*thetadot */
    const double m_X_thetadot2 = m_X_thetadot * thetadot;  /* X*thetadot^2 */
    const double m_theta_thetadot2 = m_theta_thetadot * thetadot;  /* theta*thetadot^2 */
    const double m_Xdot_thetadot2 = m_Xdot_thetadot * thetadot;  /* Xdot*thetadot^2 */
    const double m_thetadot3 = m_thetadot2 * thetadot;  /* thetadot^3 */

    /* u[0] = u */
    u[0] =
        /* degree 1 */
        + 1.0 * X
        + 27.561753663812187 * theta
        + 2.137548571799403 * Xdot
        + 5.3776066957290025 * thetadot
        /* degree 3 */
        - 0.005646661928942022 * m_X2_theta
        + 0.03542664040960024 * m_X_theta2
        + 10.222225943400035 * m_theta3
        - 0.0002582236124129707 * m_X2_Xdot
        - 0.023820059818405116 * m_X_theta_Xdot
        + 0.11116332906553565 * m_theta2_Xdot
        - 0.0011748424154218399 * m_X_Xdot2
        - 0.025981768090699423 * m_theta_Xdot2
        - 0.0013437812343397063 * m_Xdot3
        - 0.0008641630381290464 * m_X2_thetadot
        + 0.11288270026634298 * m_X_theta_thetadot
        + 5.627515325437788 * m_theta2_thetadot
        - 0.00393193118088523 * m_X_Xdot_thetadot
        + 0.20695338992623752 * m_theta_Xdot_thetadot
        - 0.004587885594738993 * m_Xdot2_thetadot
        + 2.5772732330489053e-05 * m_X_thetadot2
        + 0.6748495495352286 * m_theta_thetadot2
        - 0.0013009375816167912 * m_Xdot_thetadot2
        + 0.015419447521049871 * m_thetadot3;
}

/* feedback_gradient: G[j n + i] = du_j/dx_i of feedback_law, its terms differentiated
 * one by one (degree 2). */
static void feedback_gradient(const double *x, double *G)
{
    const double X = x[0];
    const double theta = x[1];
    const double Xdot = x[2];
    const double thetadot = x[3];

    /* degree-2 monomials */
    const double m_X2 = X * X;  /* X^2 */
    const double m_X_theta = X * theta;  /* X*theta */
    const double m_theta2 = theta * theta;  /* theta^2 */
    const double m_X_Xdot = X * Xdot;  /* X*Xdot */
    const double m_theta_Xdot = theta * Xdot;  /* theta*Xdot */
    const double m_Xdot2 = Xdot * Xdot;  /* Xdot^2 */
    const double m_X_thetadot = X * thetadot;  /* X*thetadot */
    const double m_theta_thetadot = theta * thetadot;  /* theta*thetadot */
    const double m_Xdot_thetadot = Xdot * thetadot;  /* Xdot*thetadot */
    const double m_thetadot2 = thetadot * thetadot;  /* thetadot^2 */

    /* G[0] = du/dX */
    G[0] =
        /* degree 0 */
        + 1.0
        /* degree 2 */
        - 0.011293323857884044 * m_X_theta
        + 0.03542664040960024 * m_theta2
        - 0.0005164472248259413 * m_X_Xdot
        - 0.023820059818405116 * m_theta_Xdot
        - 0.0011748424154218399 * m_Xdot2
        - 0.0017283260762580928 * m_X_thetadot
        + 0.11288270026634298 * m_theta_thetadot
        - 0.00393193118088523 * m_Xdot_thetadot
        + 2.5772732330489053e-05 * m_thetadot2;

    /* G[1] = du/dtheta */
    G[1] =
        /* degree 0 */
        + 27.561753663812187
        /* degree 2 */
        - 0.005646661928942022 * m_X2
        + 0.07085328081920048 * m_X_theta
        + 30.666677830200108 * m_theta2
        - 0.023820059818405116 * m_X_Xdot
        + 0.2223266581310713 * m_theta_Xdot
        - 0.025981768090699423 * m_Xdot2
        + 0.11288270026634298 * m_X_thetadot
        + 11.255030650875575 * m_theta_thetadot
        + 0.20695338992623752 * m_Xdot_thetadot
        + 0.6748495495352286 * m_thetadot2;

    /* G[2] = du/dXdot */
    G[2] =
        /* degree 0 */
        + 2.137548571799403
        /* degree 2 */
        - 0.0002582236124129707 * m_X2
        - 0.023820059818405116 * m_X_theta
        + 0.11116332906553565 * m_theta2
        - 0.0023496848308436798 * m_X_Xdot
        - 0.051963536181398845 * m_theta_Xdot
        - 0.004031343703019119 * m_Xdot2
        - 0.00393193118088523 * m_X_thetadot
        + 0.20695338992623752 * m_theta_thetadot
        - 0.009175771189477986 * m_Xdot_thetadot
        - 0.0013009375816167912 * m_thetadot2;

    /* G[3] = du/dthetadot */
    G[3] =
        /* degree 0 */
        + 5.3776066957290025
        /* degree 2 */
        - 0.0008641630381290464 * m_X2
        + 0.11288270026634298 * m_X_theta
        + 5.627515325437788 * m_theta2
        - 0.00393193118088523 * m_X_Xdot
        + 0.20695338992623752 * m_theta_Xdot
        - 0.004587885594738993 * m_Xdot2
        + 5.1545464660978106e-05 * m_X_thetadot
        + 1.3496990990704572 * m_theta_thetadot
        - 0.0026018751632335825 * m_Xdot_thetadot
        + 0.04625834256314961 * m_thetadot2;
}

/* ------------------------------------------------------------------------------ friction */

/* Sliding magnitude of eqs. (3) and (6): Fc + (Fs - Fc) exp(-(v/vs)^2). */
static double stribeck(const loop_t *s, double v)
{
    const double r = v * s->inv_vs;
    return s->FC + (s->FS - s->FC) * exp(-r * r);
}

/* |F| - Fv |v| while slipping: Fc for classic, the Stribeck curve for exponential. */
static double sliding_magnitude(const loop_t *s, double v)
{
    return s->friction == FRICTION_EXPONENTIAL ? stribeck(s, v) : s->FC;
}

/* Largest force a static contact holds at rest: Fc (classic), Fs (exponential). */
static double breakaway_force(const loop_t *s)
{
    return s->friction == FRICTION_EXPONENTIAL ? s->FS : s->FC;
}

static int is_static(const loop_t *s)
{
    return s->friction == FRICTION_CLASSIC || s->friction == FRICTION_EXPONENTIAL;
}

/* ------------------------------------------------------------------------- closed loop */

static double disturbance_at(const loop_t *s, double t)
{
    return (t >= s->pulse[0] && t < s->pulse[1]) ? s->pulse[2] : 0.0;
}

static double actuator(const loop_t *s, double u)
{
    if (s->saturation > 0.0) {
        if (u > s->saturation) return s->saturation;
        if (u < -s->saturation) return -s->saturation;
    }
    return u;
}

/* The plant at applied force 0 and 1: f(y, applied) = f0 + applied (f1 - f0), eq. (1) being
 * affine in the force; the cart acceleration is a + b applied with a = f0[IV], b > 0. */
static void affine_split(const loop_t *s, const double *y, double *f0, double *f1)
{
    const double zero = 0.0, one = 1.0;
    plant_dynamics(y, &zero, s->p, f0);
    plant_dynamics(y, &one, s->p, f1);
}

/* Force on the cart before friction: sat(u(y)) + d. */
static double input_force(const loop_t *s, double d, const double *y, double *u_out)
{
    double command;
    feedback_law(y, &command);
    const double u = actuator(s, command);
    if (u_out) *u_out = u;
    return u + d;
}

/* F_req = u + d + a/b: the friction that keeps a cart at rest at y (y[IV] taken as 0). */
static double sticking_force(loop_t *s, double d, const double *y)
{
    double at_rest[NY], f0[NX], f1[NX];
    memcpy(at_rest, y, sizeof at_rest);
    at_rest[IV] = 0.0;
    const double uin = input_force(s, d, at_rest, NULL);
    affine_split(s, at_rest, f0, f1);
    return uin + f0[IV] / (f1[IV] - f0[IV]);
}

/* Mode of a cart at rest: STUCK iff |F_req| < limit (strict, sim/stick_slip.py _decide). */
static int at_rest_mode(loop_t *s, double d, const double *y)
{
    const double f_req = sticking_force(s, d, y);
    if (fabs(f_req) < breakaway_force(s)) return STUCK;
    return f_req >= 0.0 ? FORWARD : BACKWARD;
}

/* Friction force on the cart in contact mode `mode` while it moves (slipping, or any LuGre
 * state), eqs. (2)-(6); *zdot: the LuGre bristle rate (0 for the other models). */
static double friction_force(const loop_t *s, int mode, const double *y, double *zdot)
{
    const double v = y[IV];
    *zdot = 0.0;
    if (s->friction == FRICTION_LUGRE) {
        /* |v| = mode v: the sign is fixed over a step, so the step never sees the kink of
         * |v| at v = 0 (reversals are located as events, see integrate). Eqs. (5)-(6) with
         * |v| z / g(v) = |v| sigma0 z / h(v), h the Stribeck curve: one division on the path
         * from the state to its derivative. */
        *zdot = v - mode * v * s->SIGMA0 * y[IZ] / stribeck(s, v);
        return s->SIGMA0 * y[IZ] + s->SIGMA1 * *zdot + s->FV * v; /* eq. (4) */
    }
    /* Slipping: F = mode h(v) + Fv v, eqs. (2)-(3) with sign(v) fixed by the mode. */
    return is_static(s) ? mode * sliding_magnitude(s, v) + s->FV * v : 0.0;
}

/* Closed-loop right-hand side ydot = F(y) in contact mode `mode` under disturbance d; the
 * actuator force and the friction force are returned through u_out and F_out (may be NULL). */
static void closed_loop(loop_t *s, int mode, double d, const double *y, double *dy,
                        double *u_out, double *F_out)
{
    double u, F;
    const double uin = input_force(s, d, y, &u);
    s->n_rhs++;
    if (is_static(s) && mode == STUCK) {
        /* Xddot = a + b applied = 0: applied = -a/b, F = uin + a/b. */
        double f0[NX], f1[NX];
        affine_split(s, y, f0, f1);
        const double alpha = -f0[IV] / (f1[IV] - f0[IV]);
        F = uin - alpha;
        for (int i = 0; i < NX; ++i) dy[i] = f0[i] + alpha * (f1[i] - f0[i]);
        dy[IX] = 0.0;
        dy[IV] = 0.0;
        dy[IZ] = 0.0;
    } else {
        double zdot;
        F = friction_force(s, mode, y, &zdot);
        const double applied = uin - F;
        plant_dynamics(y, &applied, s->p, dy);
        dy[IZ] = zdot;
    }
    if (u_out) *u_out = u;
    if (F_out) *F_out = F;
}

/* Actuator and friction forces at y for an output row, as closed_loop returns them, without
 * the plant dynamics unless a stuck cart needs them for its holding force. */
static void loop_forces(loop_t *s, int mode, double d, const double *y, double *u, double *F)
{
    if (is_static(s) && mode == STUCK) {
        double dy[NY];
        closed_loop(s, mode, d, y, dy, u, F);
        s->n_rhs--; /* output, not integration */
        return;
    }
    double zdot;
    (void)input_force(s, d, y, u);
    *F = friction_force(s, mode, y, &zdot);
}

/* ---------------------------------------------------------------------------- integrators */

/* Dormand & Prince, "A family of embedded Runge-Kutta formulae", J. Comp. Appl. Math. 6
 * (1980); dense output of Hairer, Norsett & Wanner, Solving ODE I, sec. II.6 (DOPRI5). */
/* Nodes c = (0, 1/5, 3/10, 4/5, 8/9, 1, 1) are not needed: within a step the closed loop is
 * autonomous (the disturbance is constant between breakpoints). */
static const double A21 = 1.0 / 5.0;
static const double A31 = 3.0 / 40.0, A32 = 9.0 / 40.0;
static const double A41 = 44.0 / 45.0, A42 = -56.0 / 15.0, A43 = 32.0 / 9.0;
static const double A51 = 19372.0 / 6561.0, A52 = -25360.0 / 2187.0, A53 = 64448.0 / 6561.0,
                    A54 = -212.0 / 729.0;
static const double A61 = 9017.0 / 3168.0, A62 = -355.0 / 33.0, A63 = 46732.0 / 5247.0,
                    A64 = 49.0 / 176.0, A65 = -5103.0 / 18656.0;
static const double A71 = 35.0 / 384.0, A73 = 500.0 / 1113.0, A74 = 125.0 / 192.0,
                    A75 = -2187.0 / 6784.0, A76 = 11.0 / 84.0;
static const double E1 = 71.0 / 57600.0, E3 = -71.0 / 16695.0, E4 = 71.0 / 1920.0,
                    E5 = -17253.0 / 339200.0, E6 = 22.0 / 525.0, E7 = -1.0 / 40.0;
static const double D1 = -12715105075.0 / 11282082432.0, D3 = 87487479700.0 / 32700410799.0,
                    D4 = -10690763975.0 / 1880347072.0, D5 = 701980252875.0 / 199316789632.0,
                    D6 = -1453857185.0 / 822651844.0, D7 = 69997945.0 / 29380423.0;

/* Dense output on [t0, t0 + h], th1 = 1 - th (r1..r8 are r[0]..r[7]):
 *   degree 4 (RK4, DOPRI5): y(t0 + th h) = r1 + th (r2 + th1 (r3 + th (r4 + th1 r5)));
 *   degree 7 (DOP853):      ... r4 + th1 (r5 + th (r6 + th1 (r7 + th r8))) ...
 * With r5 = 0 this is the cubic Hermite interpolant of the end values and slopes (RK4).
 * A DOP853 step leaves r5..r8 pending: dense_eval computes them on first use. */
typedef struct {
    double t0, h;
    int degree;
    double r[8][NY];
    int pending, mode; /* DOP853: r5..r8 not yet computed; the step's contact mode */
    double d;          /* DOP853: the step's disturbance */
    double k[16][NY];  /* DOP853: the stages k1..k16 */
} dense_t;

static void dop853_dense(loop_t *s, dense_t *q);

static void dense_eval(loop_t *s, dense_t *q, double th, double *y)
{
    const double th1 = 1.0 - th;
    if (q->degree == 4) {
        for (int i = 0; i < NY; ++i)
            y[i] = q->r[0][i] +
                   th * (q->r[1][i] + th1 * (q->r[2][i] + th * (q->r[3][i] + th1 * q->r[4][i])));
        return;
    }
    if (q->pending) dop853_dense(s, q);
    for (int i = 0; i < NY; ++i) {
        const double tail = q->r[4][i] + th * (q->r[5][i] + th1 * (q->r[6][i] + th * q->r[7][i]));
        y[i] = q->r[0][i] + th * (q->r[1][i] + th1 * (q->r[2][i] + th * (q->r[3][i] + th1 * tail)));
    }
}

/* Fill r1..r4 from the end values and slopes (r5 := 0, degree 4; the caller may add more). */
static void dense_hermite(dense_t *q, double t0, double h, const double *y0, const double *y1,
                          const double *k1, const double *k7)
{
    q->t0 = t0;
    q->h = h;
    q->degree = 4;
    q->pending = 0;
    for (int i = 0; i < NY; ++i) {
        const double ydiff = y1[i] - y0[i], bspl = h * k1[i] - ydiff;
        q->r[0][i] = y0[i];
        q->r[1][i] = ydiff;
        q->r[2][i] = bspl;
        q->r[3][i] = ydiff - h * k7[i] - bspl;
        q->r[4][i] = 0.0;
    }
}

/* One RK4 step of size h from (y, k1 = ydot(y)): y1, k7 = ydot(y1), dense output. */
static void rk4_step(loop_t *s, int mode, double d, double t, const double *y, const double *k1,
                     double h, double *y1, double *k7, dense_t *q)
{
    double k2[NY], k3[NY], k4[NY], w[NY];
    for (int i = 0; i < NY; ++i) w[i] = y[i] + 0.5 * h * k1[i];
    closed_loop(s, mode, d, w, k2, NULL, NULL);
    for (int i = 0; i < NY; ++i) w[i] = y[i] + 0.5 * h * k2[i];
    closed_loop(s, mode, d, w, k3, NULL, NULL);
    for (int i = 0; i < NY; ++i) w[i] = y[i] + h * k3[i];
    closed_loop(s, mode, d, w, k4, NULL, NULL);
    for (int i = 0; i < NY; ++i) y1[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    closed_loop(s, mode, d, y1, k7, NULL, NULL);
    dense_hermite(q, t, h, y, y1, k1, k7);
}

/* Number of components in the error norm: z only moves with LuGre. */
static int n_error(const loop_t *s)
{
    return s->friction == FRICTION_LUGRE ? NY : NX;
}

/* One DOPRI5 step of size h from (y, k1): y1 (5th order), k7 = ydot(y1), dense output;
 * returns the error norm of the embedded 4th-order estimate. */
static double dopri5_step(loop_t *s, int mode, double d, double t, const double *y,
                          const double *k1, double h, double *y1, double *k7, dense_t *q)
{
    double k2[NY], k3[NY], k4[NY], k5[NY], k6[NY], w[NY];
    for (int i = 0; i < NY; ++i) w[i] = y[i] + h * A21 * k1[i];
    closed_loop(s, mode, d, w, k2, NULL, NULL);
    for (int i = 0; i < NY; ++i) w[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
    closed_loop(s, mode, d, w, k3, NULL, NULL);
    for (int i = 0; i < NY; ++i) w[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
    closed_loop(s, mode, d, w, k4, NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
    closed_loop(s, mode, d, w, k5, NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
    closed_loop(s, mode, d, w, k6, NULL, NULL);
    for (int i = 0; i < NY; ++i)
        y1[i] = y[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
    closed_loop(s, mode, d, y1, k7, NULL, NULL);
    const int ne = n_error(s);
    double sum = 0.0;
    for (int i = 0; i < ne; ++i) {
        const double e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] +
                              E7 * k7[i]);
        const double sk = s->atol + s->rtol * larger(fabs(y[i]), fabs(y1[i]));
        sum += (e / sk) * (e / sk);
    }
    dense_hermite(q, t, h, y, y1, k1, k7);
    for (int i = 0; i < NY; ++i)
        q->r[4][i] = h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] +
                          D7 * k7[i]);
    return sqrt(sum / ne);
}

/* DOP853: the explicit Runge-Kutta pair of order 8(5, 3) of Dormand & Prince, with the
 * code and coefficients of Hairer (Hairer, Norsett & Wanner, Solving ODE I, 2nd ed.,
 * sec. II.10, dop853.f): 12 stages and FSAL (12 right-hand sides per step), error
 * err = |h| err5^2 / sqrt(ne (err5^2 + 0.01 err3^2)) from the 5th- and 3rd-order
 * estimators (err5, err3: sums of squares of the scaled estimates), 7th-order dense
 * output from 3 extra stages. The extra stages are computed only when a step's
 * interior is needed (an output time inside it or an event to locate): dop853_dense. */
static const double DP8_A_2_1 = 5.26001519587677318785587544488e-2;
static const double DP8_A_3_1 = 1.97250569845378994544595329183e-2;
static const double DP8_A_3_2 = 5.91751709536136983633785987549e-2;
static const double DP8_A_4_1 = 2.95875854768068491816892993775e-2;
static const double DP8_A_4_3 = 8.87627564304205475450678981324e-2;
static const double DP8_A_5_1 = 2.41365134159266685502369798665e-1;
static const double DP8_A_5_3 = -8.84549479328286085344864962717e-1;
static const double DP8_A_5_4 = 9.24834003261792003115737966543e-1;
static const double DP8_A_6_1 = 3.7037037037037037037037037037e-2;
static const double DP8_A_6_4 = 1.70828608729473871279604482173e-1;
static const double DP8_A_6_5 = 1.25467687566822425016691814123e-1;
static const double DP8_A_7_1 = 3.7109375e-2;
static const double DP8_A_7_4 = 1.70252211019544039314978060272e-1;
static const double DP8_A_7_5 = 6.02165389804559606850219397283e-2;
static const double DP8_A_7_6 = -1.7578125e-2;
static const double DP8_A_8_1 = 3.70920001185047927108779319836e-2;
static const double DP8_A_8_4 = 1.70383925712239993810214054705e-1;
static const double DP8_A_8_5 = 1.07262030446373284651809199168e-1;
static const double DP8_A_8_6 = -1.53194377486244017527936158236e-2;
static const double DP8_A_8_7 = 8.27378916381402288758473766002e-3;
static const double DP8_A_9_1 = 6.24110958716075717114429577812e-1;
static const double DP8_A_9_4 = -3.36089262944694129406857109825;
static const double DP8_A_9_5 = -8.68219346841726006818189891453e-1;
static const double DP8_A_9_6 = 2.75920996994467083049415600797e1;
static const double DP8_A_9_7 = 2.01540675504778934086186788979e1;
static const double DP8_A_9_8 = -4.34898841810699588477366255144e1;
static const double DP8_A_10_1 = 4.77662536438264365890433908527e-1;
static const double DP8_A_10_4 = -2.48811461997166764192642586468;
static const double DP8_A_10_5 = -5.90290826836842996371446475743e-1;
static const double DP8_A_10_6 = 2.12300514481811942347288949897e1;
static const double DP8_A_10_7 = 1.52792336328824235832596922938e1;
static const double DP8_A_10_8 = -3.32882109689848629194453265587e1;
static const double DP8_A_10_9 = -2.03312017085086261358222928593e-2;
static const double DP8_A_11_1 = -9.3714243008598732571704021658e-1;
static const double DP8_A_11_4 = 5.18637242884406370830023853209;
static const double DP8_A_11_5 = 1.09143734899672957818500254654;
static const double DP8_A_11_6 = -8.14978701074692612513997267357;
static const double DP8_A_11_7 = -1.85200656599969598641566180701e1;
static const double DP8_A_11_8 = 2.27394870993505042818970056734e1;
static const double DP8_A_11_9 = 2.49360555267965238987089396762;
static const double DP8_A_11_10 = -3.0467644718982195003823669022;
static const double DP8_A_12_1 = 2.27331014751653820792359768449;
static const double DP8_A_12_4 = -1.05344954667372501984066689879e1;
static const double DP8_A_12_5 = -2.00087205822486249909675718444;
static const double DP8_A_12_6 = -1.79589318631187989172765950534e1;
static const double DP8_A_12_7 = 2.79488845294199600508499808837e1;
static const double DP8_A_12_8 = -2.85899827713502369474065508674;
static const double DP8_A_12_9 = -8.87285693353062954433549289258;
static const double DP8_A_12_10 = 1.23605671757943030647266201528e1;
static const double DP8_A_12_11 = 6.43392746015763530355970484046e-1;
static const double DP8_B_1 = 5.42937341165687622380535766363e-2;
static const double DP8_B_6 = 4.45031289275240888144113950566;
static const double DP8_B_7 = 1.89151789931450038304281599044;
static const double DP8_B_8 = -5.8012039600105847814672114227;
static const double DP8_B_9 = 3.1116436695781989440891606237e-1;
static const double DP8_B_10 = -1.52160949662516078556178806805e-1;
static const double DP8_B_11 = 2.01365400804030348374776537501e-1;
static const double DP8_B_12 = 4.47106157277725905176885569043e-2;
static const double DP8_A_14_1 = 5.61675022830479523392909219681e-2;
static const double DP8_A_14_7 = 2.53500210216624811088794765333e-1;
static const double DP8_A_14_8 = -2.46239037470802489917441475441e-1;
static const double DP8_A_14_9 = -1.24191423263816360469010140626e-1;
static const double DP8_A_14_10 = 1.5329179827876569731206322685e-1;
static const double DP8_A_14_11 = 8.20105229563468988491666602057e-3;
static const double DP8_A_14_12 = 7.56789766054569976138603589584e-3;
static const double DP8_A_14_13 = -8.298e-3;
static const double DP8_A_15_1 = 3.18346481635021405060768473261e-2;
static const double DP8_A_15_6 = 2.83009096723667755288322961402e-2;
static const double DP8_A_15_7 = 5.35419883074385676223797384372e-2;
static const double DP8_A_15_8 = -5.49237485713909884646569340306e-2;
static const double DP8_A_15_11 = -1.08347328697249322858509316994e-4;
static const double DP8_A_15_12 = 3.82571090835658412954920192323e-4;
static const double DP8_A_15_13 = -3.40465008687404560802977114492e-4;
static const double DP8_A_15_14 = 1.41312443674632500278074618366e-1;
static const double DP8_A_16_1 = -4.28896301583791923408573538692e-1;
static const double DP8_A_16_6 = -4.69762141536116384314449447206;
static const double DP8_A_16_7 = 7.68342119606259904184240953878;
static const double DP8_A_16_8 = 4.06898981839711007970213554331;
static const double DP8_A_16_9 = 3.56727187455281109270669543021e-1;
static const double DP8_A_16_13 = -1.39902416515901462129418009734e-3;
static const double DP8_A_16_14 = 2.9475147891527723389556272149;
static const double DP8_A_16_15 = -9.15095847217987001081870187138;
static const double DP8_E5_1 = 0.1312004499419488073250102996e-1;
static const double DP8_E5_6 = -0.1225156446376204440720569753e+1;
static const double DP8_E5_7 = -0.4957589496572501915214079952;
static const double DP8_E5_8 = 0.1664377182454986536961530415e+1;
static const double DP8_E5_9 = -0.3503288487499736816886487290;
static const double DP8_E5_10 = 0.3341791187130174790297318841;
static const double DP8_E5_11 = 0.8192320648511571246570742613e-1;
static const double DP8_E5_12 = -0.2235530786388629525884427845e-1;
static const double DP8_BHH_1 = 0.244094488188976377952755905512;
static const double DP8_BHH_9 = 0.733846688281611857341361741547;
static const double DP8_BHH_12 = 0.220588235294117647058823529412e-1;
static const double DP8_D_4_1 = -0.84289382761090128651353491142e+1;
static const double DP8_D_4_6 = 0.56671495351937776962531783590;
static const double DP8_D_4_7 = -0.30689499459498916912797304727e+1;
static const double DP8_D_4_8 = 0.23846676565120698287728149680e+1;
static const double DP8_D_4_9 = 0.21170345824450282767155149946e+1;
static const double DP8_D_4_10 = -0.87139158377797299206789907490;
static const double DP8_D_4_11 = 0.22404374302607882758541771650e+1;
static const double DP8_D_4_12 = 0.63157877876946881815570249290;
static const double DP8_D_4_13 = -0.88990336451333310820698117400e-1;
static const double DP8_D_4_14 = 0.18148505520854727256656404962e+2;
static const double DP8_D_4_15 = -0.91946323924783554000451984436e+1;
static const double DP8_D_4_16 = -0.44360363875948939664310572000e+1;
static const double DP8_D_5_1 = 0.10427508642579134603413151009e+2;
static const double DP8_D_5_6 = 0.24228349177525818288430175319e+3;
static const double DP8_D_5_7 = 0.16520045171727028198505394887e+3;
static const double DP8_D_5_8 = -0.37454675472269020279518312152e+3;
static const double DP8_D_5_9 = -0.22113666853125306036270938578e+2;
static const double DP8_D_5_10 = 0.77334326684722638389603898808e+1;
static const double DP8_D_5_11 = -0.30674084731089398182061213626e+2;
static const double DP8_D_5_12 = -0.93321305264302278729567221706e+1;
static const double DP8_D_5_13 = 0.15697238121770843886131091075e+2;
static const double DP8_D_5_14 = -0.31139403219565177677282850411e+2;
static const double DP8_D_5_15 = -0.93529243588444783865713862664e+1;
static const double DP8_D_5_16 = 0.35816841486394083752465898540e+2;
static const double DP8_D_6_1 = 0.19985053242002433820987653617e+2;
static const double DP8_D_6_6 = -0.38703730874935176555105901742e+3;
static const double DP8_D_6_7 = -0.18917813819516756882830838328e+3;
static const double DP8_D_6_8 = 0.52780815920542364900561016686e+3;
static const double DP8_D_6_9 = -0.11573902539959630126141871134e+2;
static const double DP8_D_6_10 = 0.68812326946963000169666922661e+1;
static const double DP8_D_6_11 = -0.10006050966910838403183860980e+1;
static const double DP8_D_6_12 = 0.77771377980534432092869265740;
static const double DP8_D_6_13 = -0.27782057523535084065932004339e+1;
static const double DP8_D_6_14 = -0.60196695231264120758267380846e+2;
static const double DP8_D_6_15 = 0.84320405506677161018159903784e+2;
static const double DP8_D_6_16 = 0.11992291136182789328035130030e+2;
static const double DP8_D_7_1 = -0.25693933462703749003312586129e+2;
static const double DP8_D_7_6 = -0.15418974869023643374053993627e+3;
static const double DP8_D_7_7 = -0.23152937917604549567536039109e+3;
static const double DP8_D_7_8 = 0.35763911791061412378285349910e+3;
static const double DP8_D_7_9 = 0.93405324183624310003907691704e+2;
static const double DP8_D_7_10 = -0.37458323136451633156875139351e+2;
static const double DP8_D_7_11 = 0.10409964950896230045147246184e+3;
static const double DP8_D_7_12 = 0.29840293426660503123344363579e+2;
static const double DP8_D_7_13 = -0.43533456590011143754432175058e+2;
static const double DP8_D_7_14 = 0.96324553959188282948394950600e+2;
static const double DP8_D_7_15 = -0.39177261675615439165231486172e+2;
static const double DP8_D_7_16 = -0.14972683625798562581422125276e+3;

/* One DOP853 step of size h from (y, k1): y1 (8th order), k13 = ydot(y1), the dense
 * output's Hermite part (the rest pending); returns the error norm. */
static double dop853_step(loop_t *s, int mode, double d, double t, const double *y,
                          const double *k1, double h, double *y1, double *k13,
                          dense_t *q)
{
    double(*k)[NY] = q->k, w[NY], b[NY];
    q->mode = mode;
    q->d = d;
    memcpy(k[0], k1, sizeof k[0]);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_2_1 * k[0][i]);
    closed_loop(s, mode, d, w, k[1], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_3_1 * k[0][i] + DP8_A_3_2 * k[1][i]);
    closed_loop(s, mode, d, w, k[2], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_4_1 * k[0][i] + DP8_A_4_3 * k[2][i]);
    closed_loop(s, mode, d, w, k[3], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_5_1 * k[0][i] + DP8_A_5_3 * k[2][i] + DP8_A_5_4 * k[3][i]);
    closed_loop(s, mode, d, w, k[4], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_6_1 * k[0][i] + DP8_A_6_4 * k[3][i] + DP8_A_6_5 * k[4][i]);
    closed_loop(s, mode, d, w, k[5], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_7_1 * k[0][i] + DP8_A_7_4 * k[3][i] + DP8_A_7_5 * k[4][i]
                           + DP8_A_7_6 * k[5][i]);
    closed_loop(s, mode, d, w, k[6], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_8_1 * k[0][i] + DP8_A_8_4 * k[3][i] + DP8_A_8_5 * k[4][i]
                           + DP8_A_8_6 * k[5][i] + DP8_A_8_7 * k[6][i]);
    closed_loop(s, mode, d, w, k[7], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_9_1 * k[0][i] + DP8_A_9_4 * k[3][i] + DP8_A_9_5 * k[4][i]
                           + DP8_A_9_6 * k[5][i] + DP8_A_9_7 * k[6][i] + DP8_A_9_8 * k[7][i]);
    closed_loop(s, mode, d, w, k[8], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_10_1 * k[0][i] + DP8_A_10_4 * k[3][i] + DP8_A_10_5 * k[4][i]
                           + DP8_A_10_6 * k[5][i] + DP8_A_10_7 * k[6][i] + DP8_A_10_8 * k[7][i]
                           + DP8_A_10_9 * k[8][i]);
    closed_loop(s, mode, d, w, k[9], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_11_1 * k[0][i] + DP8_A_11_4 * k[3][i] + DP8_A_11_5 * k[4][i]
                           + DP8_A_11_6 * k[5][i] + DP8_A_11_7 * k[6][i] + DP8_A_11_8 * k[7][i]
                           + DP8_A_11_9 * k[8][i] + DP8_A_11_10 * k[9][i]);
    closed_loop(s, mode, d, w, k[10], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_12_1 * k[0][i] + DP8_A_12_4 * k[3][i] + DP8_A_12_5 * k[4][i]
                           + DP8_A_12_6 * k[5][i] + DP8_A_12_7 * k[6][i] + DP8_A_12_8 * k[7][i]
                           + DP8_A_12_9 * k[8][i] + DP8_A_12_10 * k[9][i]
                           + DP8_A_12_11 * k[10][i]);
    closed_loop(s, mode, d, w, k[11], NULL, NULL);
    for (int i = 0; i < NY; ++i) {
        b[i] = DP8_B_1 * k[0][i] + DP8_B_6 * k[5][i] + DP8_B_7 * k[6][i] + DP8_B_8 * k[7][i]
               + DP8_B_9 * k[8][i] + DP8_B_10 * k[9][i] + DP8_B_11 * k[10][i]
               + DP8_B_12 * k[11][i];
        y1[i] = y[i] + h * b[i];
    }
    closed_loop(s, mode, d, y1, k[12], NULL, NULL);
    memcpy(k13, k[12], sizeof k[12]);
    const int ne = n_error(s);
    double err5 = 0.0, err3 = 0.0;
    for (int i = 0; i < ne; ++i) {
        const double sk = s->atol + s->rtol * larger(fabs(y[i]), fabs(y1[i]));
        const double e3 = b[i] - (DP8_BHH_1 * k[0][i] + DP8_BHH_9 * k[8][i]
                                  + DP8_BHH_12 * k[11][i]);
        const double e5 = DP8_E5_1 * k[0][i] + DP8_E5_6 * k[5][i] + DP8_E5_7 * k[6][i]
                          + DP8_E5_8 * k[7][i] + DP8_E5_9 * k[8][i] + DP8_E5_10 * k[9][i]
                          + DP8_E5_11 * k[10][i] + DP8_E5_12 * k[11][i];
        err3 += (e3 / sk) * (e3 / sk);
        err5 += (e5 / sk) * (e5 / sk);
    }
    double deno = err5 + 0.01 * err3;
    if (deno <= 0.0) deno = 1.0;
    dense_hermite(q, t, h, y, y1, k[0], k[12]);
    q->degree = 7;
    q->pending = 1;
    return fabs(h) * err5 / sqrt(ne * deno);
}

/* The 7th-order part r5..r8 of a DOP853 step's dense output: stages 14-16 from the
 * step's start y = r1, then r_{m+1} = h sum_j d_mj k_j (m = 4..7). */
static void dop853_dense(loop_t *s, dense_t *q)
{
    double(*k)[NY] = q->k, w[NY];
    const double h = q->h, *y = q->r[0];
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_14_1 * k[0][i] + DP8_A_14_7 * k[6][i] + DP8_A_14_8 * k[7][i]
                           + DP8_A_14_9 * k[8][i] + DP8_A_14_10 * k[9][i]
                           + DP8_A_14_11 * k[10][i] + DP8_A_14_12 * k[11][i]
                           + DP8_A_14_13 * k[12][i]);
    closed_loop(s, q->mode, q->d, w, k[13], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_15_1 * k[0][i] + DP8_A_15_6 * k[5][i] + DP8_A_15_7 * k[6][i]
                           + DP8_A_15_8 * k[7][i] + DP8_A_15_11 * k[10][i]
                           + DP8_A_15_12 * k[11][i] + DP8_A_15_13 * k[12][i]
                           + DP8_A_15_14 * k[13][i]);
    closed_loop(s, q->mode, q->d, w, k[14], NULL, NULL);
    for (int i = 0; i < NY; ++i)
        w[i] = y[i] + h * (DP8_A_16_1 * k[0][i] + DP8_A_16_6 * k[5][i] + DP8_A_16_7 * k[6][i]
                           + DP8_A_16_8 * k[7][i] + DP8_A_16_9 * k[8][i]
                           + DP8_A_16_13 * k[12][i] + DP8_A_16_14 * k[13][i]
                           + DP8_A_16_15 * k[14][i]);
    closed_loop(s, q->mode, q->d, w, k[15], NULL, NULL);
    for (int i = 0; i < NY; ++i) {
        q->r[4][i] = h * (DP8_D_4_1 * k[0][i] + DP8_D_4_6 * k[5][i] + DP8_D_4_7 * k[6][i]
                          + DP8_D_4_8 * k[7][i] + DP8_D_4_9 * k[8][i] + DP8_D_4_10 * k[9][i]
                          + DP8_D_4_11 * k[10][i] + DP8_D_4_12 * k[11][i]
                          + DP8_D_4_13 * k[12][i] + DP8_D_4_14 * k[13][i]
                          + DP8_D_4_15 * k[14][i] + DP8_D_4_16 * k[15][i]);
        q->r[5][i] = h * (DP8_D_5_1 * k[0][i] + DP8_D_5_6 * k[5][i] + DP8_D_5_7 * k[6][i]
                          + DP8_D_5_8 * k[7][i] + DP8_D_5_9 * k[8][i] + DP8_D_5_10 * k[9][i]
                          + DP8_D_5_11 * k[10][i] + DP8_D_5_12 * k[11][i]
                          + DP8_D_5_13 * k[12][i] + DP8_D_5_14 * k[13][i]
                          + DP8_D_5_15 * k[14][i] + DP8_D_5_16 * k[15][i]);
        q->r[6][i] = h * (DP8_D_6_1 * k[0][i] + DP8_D_6_6 * k[5][i] + DP8_D_6_7 * k[6][i]
                          + DP8_D_6_8 * k[7][i] + DP8_D_6_9 * k[8][i] + DP8_D_6_10 * k[9][i]
                          + DP8_D_6_11 * k[10][i] + DP8_D_6_12 * k[11][i]
                          + DP8_D_6_13 * k[12][i] + DP8_D_6_14 * k[13][i]
                          + DP8_D_6_15 * k[14][i] + DP8_D_6_16 * k[15][i]);
        q->r[7][i] = h * (DP8_D_7_1 * k[0][i] + DP8_D_7_6 * k[5][i] + DP8_D_7_7 * k[6][i]
                          + DP8_D_7_8 * k[7][i] + DP8_D_7_9 * k[8][i] + DP8_D_7_10 * k[9][i]
                          + DP8_D_7_11 * k[10][i] + DP8_D_7_12 * k[11][i]
                          + DP8_D_7_13 * k[12][i] + DP8_D_7_14 * k[13][i]
                          + DP8_D_7_15 * k[14][i] + DP8_D_7_16 * k[15][i]);
    }
    q->pending = 0;
    s->n_dense++;
}

/* RODAS4: Hairer & Wanner's stiffly accurate Rosenbrock method of order 4 (6 stages, embedded
 * order 3), Solving ODE II (1996), sec. IV.7, coefficients of rodas.f in the C-form of KPP
 * (Sandu et al.): with G = I / (gamma h) - J,
 *   G K_i = f(y + sum_j A_ij K_j) + sum_j (C_ij / h) K_j,  y1 = y + sum_i M_i K_i,
 *   error = K_6 (the difference to the embedded solution).
 * J = df/dy analytic (jacobian below; the method is a Rosenbrock, not a W, method, so its
 * order assumes an exact J), by central differences only for a stuck cart. Linearly implicit: the stiff bristle mode costs
 * no step-size limit. Dense output: cubic Hermite from the step's end values and slopes.
 * A and C are strictly lower triangular, stored by rows: stage i = 2..6 (1-based) reads
 * A[(i-1)(i-2)/2 + j - 1], j = 1..i-1. */
static const double RODAS4_GAMMA = 0.25;
static const double RODAS4_A[15] = {
    1.544000000000000, 0.9466785280815826, 0.2557011698983284, 3.314825187068521,
    2.896124015972201, 0.9986419139977817, 1.221224509226641, 6.019134481288629,
    12.53708332932087, -0.6878860361058950, 1.221224509226641, 6.019134481288629,
    12.53708332932087, -0.6878860361058950, 1.0};
static const double RODAS4_C[15] = {
    -5.668800000000000, -2.430093356833875, -0.2063599157091915, -0.1073529058151375,
    -9.594562251023355, -20.47028614809616, 7.496443313967647, -10.24680431464352,
    -33.99990352819905, 11.70890893206160, 8.083246795921522, -7.981132988064893,
    -31.52159432874371, 16.31930543123136, -6.058818238834054};
static const double RODAS4_M[6] = {
    1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950, 1.0, 1.0};

/* J = df/dy at y by central differences, increments eps^(1/3) max(|y_j|, 1e-3): errors of
 * order eps^(2/3) ~ 4e-11 relative (forward differences, sqrt(eps), left RODAS4 an error floor
 * near 1e-10 on the frictionless loop; this one sits below 1e-12). */
static void jacobian_differences(loop_t *s, int mode, double d, const double *y,
                                 double J[NY][NY])
{
    double w[NY], fp[NY], fm[NY];
    memcpy(w, y, sizeof w);
    for (int j = 0; j < NY; ++j) {
        const double delta = 6.0554544523933395e-06 * fmax(1e-3, fabs(y[j])); /* eps^(1/3) */
        w[j] = y[j] + delta;
        closed_loop(s, mode, d, w, fp, NULL, NULL);
        w[j] = y[j] - delta;
        closed_loop(s, mode, d, w, fm, NULL, NULL);
        for (int i = 0; i < NY; ++i) J[i][j] = (fp[i] - fm[i]) / (2.0 * delta);
        w[j] = y[j];
    }
}

/* J = dydot/dy of closed_loop in mode `mode`: applied = sat(u(y)) + d - F(y),
 * ydot = f(x, applied, p) (+ zdot for LuGre), so
 *   J[i][j] = A[i][j] + B[i] (du/dx_j - dF/dx_j),  J[i][IZ] = -B[i] dF/dz  (i, j < NX),
 * with A, B the plant's Jacobians (plant_jacobian), du/dx the law's gradient (0 while the
 * actuator saturates) and the friction derivatives below; F depends on v and z only. A stuck
 * cart of a static model (F the holding force, an implicit function of y) goes to
 * jacobian_differences. */
static void jacobian(loop_t *s, int mode, double d, const double *y, double J[NY][NY])
{
    if (is_static(s) && mode == STUCK) {
        jacobian_differences(s, mode, d, y, J);
        return;
    }
    double command, G[NX], A[NX * NX], B[NX], zdot;
    double dF_dv = 0.0, dF_dz = 0.0, dzdot_dv = 0.0, dzdot_dz = 0.0;
    feedback_law(y, &command);
    const double u = actuator(s, command);
    if (s->saturation > 0.0 && fabs(command) > s->saturation) {
        for (int j = 0; j < NX; ++j) G[j] = 0.0;
    } else {
        feedback_gradient(y, G);
    }
    const double F = friction_force(s, mode, y, &zdot);
    const double v = y[IV];
    if (s->friction == FRICTION_LUGRE || s->friction == FRICTION_EXPONENTIAL) {
        /* h(v) = Fc + (Fs - Fc) exp(-(v/vs)^2): h'(v) = -2 v / vs^2 (h(v) - Fc) */
        const double h = stribeck(s, v), dh = -2.0 * v * s->inv_vs * s->inv_vs * (h - s->FC);
        if (s->friction == FRICTION_LUGRE) {
            /* zdot = v - mode v sigma0 z / h(v) */
            const double q = s->SIGMA0 * y[IZ] / h;
            dzdot_dz = -mode * v * s->SIGMA0 / h;
            dzdot_dv = 1.0 - mode * q + mode * v * q * dh / h;
            dF_dz = s->SIGMA0 + s->SIGMA1 * dzdot_dz; /* F = sigma0 z + sigma1 zdot + Fv v */
            dF_dv = s->SIGMA1 * dzdot_dv + s->FV;
        } else {
            dF_dv = mode * dh + s->FV; /* F = mode h(v) + Fv v */
        }
    } else if (s->friction == FRICTION_CLASSIC) {
        dF_dv = s->FV; /* F = mode Fc + Fv v */
    }
    const double applied = u + d - F;
    plant_jacobian(y, &applied, s->p, A, B);
    for (int i = 0; i < NX; ++i) {
        for (int j = 0; j < NX; ++j)
            J[i][j] = A[i * NX + j] + B[i] * (G[j] - (j == IV ? dF_dv : 0.0));
        J[i][IZ] = -B[i] * dF_dz;
    }
    for (int j = 0; j < NY; ++j) J[IZ][j] = 0.0;
    J[IZ][IV] = dzdot_dv;
    J[IZ][IZ] = dzdot_dz;
}

/* LU factorisation with partial pivoting of the NY x NY matrix A in place; 0 if singular. */
static int lu_factor(double A[NY][NY], int piv[NY])
{
    for (int k = 0; k < NY; ++k) {
        int p = k;
        for (int i = k + 1; i < NY; ++i)
            if (fabs(A[i][k]) > fabs(A[p][k])) p = i;
        piv[k] = p;
        if (A[p][k] == 0.0) return 0;
        if (p != k) /* columns k.. only: the multipliers left of k stay with their rows, as
                     * lu_solve, which exchanges b step by step, expects (LINPACK's dgefa) */
            for (int j = k; j < NY; ++j) {
                const double tmp = A[k][j];
                A[k][j] = A[p][j];
                A[p][j] = tmp;
            }
        for (int i = k + 1; i < NY; ++i) {
            const double l = A[i][k] / A[k][k];
            A[i][k] = l;
            for (int j = k + 1; j < NY; ++j) A[i][j] -= l * A[k][j];
        }
    }
    return 1;
}

/* Solve (LU) x = b in place, with the pivots of lu_factor (A is not modified). */
static void lu_solve(double A[NY][NY], const int piv[NY], double *b)
{
    for (int k = 0; k < NY; ++k) {
        const double tmp = b[k];
        b[k] = b[piv[k]];
        b[piv[k]] = tmp;
        for (int i = k + 1; i < NY; ++i) b[i] -= A[i][k] * b[k];
    }
    for (int k = NY - 1; k >= 0; --k) {
        for (int j = k + 1; j < NY; ++j) b[k] -= A[k][j] * b[j];
        b[k] /= A[k][k];
    }
}

/* One RODAS4 step of size h from (y, k1 = f(y)): y1, k7 = f(y1), Hermite dense output;
 * returns the error norm (NaN if the iteration matrix is singular: the step is rejected). */
static double rodas4_step(loop_t *s, int mode, double d, double t, const double *y,
                          const double *k1, double h, double *y1, double *k7, dense_t *q)
{
    double J[NY][NY], G[NY][NY], K[6][NY], w[NY], f[NY];
    int piv[NY];
    jacobian(s, mode, d, y, J);
    for (int i = 0; i < NY; ++i)
        for (int j = 0; j < NY; ++j) G[i][j] = (i == j ? 1.0 / (RODAS4_GAMMA * h) : 0.0) - J[i][j];
    if (!lu_factor(G, piv)) return NAN;
    for (int st = 0; st < 6; ++st) {
        const int base = st * (st - 1) / 2; /* row st of the strictly lower triangles */
        if (st == 0) {
            memcpy(f, k1, sizeof f);
        } else {
            memcpy(w, y, sizeof w);
            for (int j = 0; j < st; ++j)
                for (int i = 0; i < NY; ++i) w[i] += RODAS4_A[base + j] * K[j][i];
            closed_loop(s, mode, d, w, f, NULL, NULL);
        }
        for (int i = 0; i < NY; ++i) {
            K[st][i] = f[i];
            for (int j = 0; j < st; ++j) K[st][i] += RODAS4_C[base + j] / h * K[j][i];
        }
        lu_solve(G, piv, K[st]);
    }
    for (int i = 0; i < NY; ++i) {
        y1[i] = y[i];
        for (int j = 0; j < 6; ++j) y1[i] += RODAS4_M[j] * K[j][i];
    }
    closed_loop(s, mode, d, y1, k7, NULL, NULL);
    const int ne = n_error(s);
    double sum = 0.0;
    for (int i = 0; i < ne; ++i) {
        const double sk = s->atol + s->rtol * larger(fabs(y[i]), fabs(y1[i]));
        sum += (K[5][i] / sk) * (K[5][i] / sk);
    }
    dense_hermite(q, t, h, y, y1, k1, k7);
    return sqrt(sum / ne);
}

/* Initial step of an adaptive method of order `order` (Hairer, Solving ODE I, sec. II.4,
 * "starting step size"). */
static double initial_step(loop_t *s, int mode, double d, const double *y, const double *k1,
                           double h_max, int order)
{
    double w[NY], f1[NY], dnf = 0.0, dny = 0.0, der2 = 0.0, h;
    const int ne = n_error(s);
    for (int i = 0; i < ne; ++i) {
        const double sk = s->atol + s->rtol * fabs(y[i]);
        dnf += (k1[i] / sk) * (k1[i] / sk);
        dny += (y[i] / sk) * (y[i] / sk);
    }
    h = (dnf <= 1e-10 || dny <= 1e-10) ? 1e-6 : 0.01 * sqrt(dny / dnf);
    h = fmin(h, h_max);
    for (int i = 0; i < NY; ++i) w[i] = y[i] + h * k1[i];
    closed_loop(s, mode, d, w, f1, NULL, NULL);
    for (int i = 0; i < ne; ++i) {
        const double sk = s->atol + s->rtol * fabs(y[i]);
        der2 += ((f1[i] - k1[i]) / sk) * ((f1[i] - k1[i]) / sk);
    }
    der2 = sqrt(der2) / h;
    const double der12 = fmax(der2, sqrt(dnf));
    const double h1 = der12 <= 1e-15 ? fmax(1e-6, h * 1e-3) : pow(0.01 / der12, 1.0 / order);
    return fmin(fmin(100.0 * h, h1), h_max);
}

/* ------------------------------------------------------------------------------- events */

enum { EV_FALL, EV_SLIP_END, EV_BREAK_FORWARD, EV_BREAK_BACKWARD, N_EVENTS };

/* Event functions, each negative inside the current mode and >= 0 once it has fired. */
static double event_value(loop_t *s, int ev, int mode, double d, const double *y)
{
    switch (ev) {
    case EV_FALL:
        return fabs(y[ITH]) - HALF_PI;
    case EV_SLIP_END: /* the slipping velocity reaches zero */
        return -mode * y[IV];
    case EV_BREAK_FORWARD:
        return sticking_force(s, d, y) - breakaway_force(s);
    default: /* EV_BREAK_BACKWARD */
        return -sticking_force(s, d, y) - breakaway_force(s);
    }
}

static int event_active(const loop_t *s, int ev, int mode)
{
    if (ev == EV_FALL) return 1;
    if (s->friction == FRICTION_LUGRE) /* a velocity reversal, from a step that starts moving */
        return ev == EV_SLIP_END && mode * s->y[IV] > 0.0;
    if (!is_static(s)) return 0;
    if (ev == EV_SLIP_END) return mode != STUCK;
    return mode == STUCK;
}

/* Earliest th in [0, 1] with event_value >= 0 on the dense output, given that it holds at
 * th = 1: Illinois regula falsi, bisecting every third iteration, to a bracket below
 * 4 eps (1 + |t|) in time. Returns the end of the final bracket (the fired side). */
static double locate(loop_t *s, int ev, int mode, double d, dense_t *q, double f_end)
{
    double y[NY];
    dense_eval(s, q, 0.0, y);
    double a = 0.0, fa = event_value(s, ev, mode, d, y), b = 1.0, fb = f_end;
    if (fa >= 0.0 && ev == EV_SLIP_END && fa == 0.0) {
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
    double step;          /* > 0: grid; <= 0: every step */
    long k_next;          /* next grid index */
    long k_last;          /* last grid index <= t_final */
    double *t, *x, *u, *F;
    long max, n;
    double t_written;     /* time of the last row */
} output_t;

static void write_row(loop_t *s, output_t *o, int mode, double d, double t, const double *y)
{
    if (o->n < o->max) {
        double u = 0.0, F = 0.0;
        if (o->u || o->F) loop_forces(s, mode, d, y, &u, &F);
        if (o->t) o->t[o->n] = t;
        if (o->x) memcpy(o->x + NY * o->n, y, sizeof(double) * NY);
        if (o->u) o->u[o->n] = u;
        if (o->F) o->F[o->n] = F;
    }
    o->n++;
    o->t_written = t;
}

/* Rows for the grid times in (q->t0, t1] of one step. */
static void write_step(loop_t *s, output_t *o, int mode, double d, dense_t *q, double t1,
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

/* A LuGre velocity reversal: v := 0, the sign of |v| flips; no mode of the contact. */
static void record_reversal(loop_t *s, int new_mode)
{
    s->y[IV] = 0.0;
    s->mode = new_mode;
    s->k1_valid = 0;
    s->n_switches++;
}

static void record_switch(loop_t *s, int new_mode)
{
    s->y[IV] = 0.0; /* at rest: exactly */
    s->mode = new_mode;
    s->k1_valid = 0;
    s->switch_times[s->n_switches % SIPC_NOC3_CLOSED_LOOP_CHATTER_EVENTS] = s->t;
    s->n_switches++;
    if (s->n_switches >= SIPC_NOC3_CLOSED_LOOP_CHATTER_EVENTS) {
        const double first = s->switch_times[s->n_switches % SIPC_NOC3_CLOSED_LOOP_CHATTER_EVENTS];
        if (s->t - first <= SIPC_NOC3_CLOSED_LOOP_CHATTER_WINDOW) s->status = SIPC_NOC3_CLOSED_LOOP_CHATTERING;
    }
}

static void update_outputs(loop_t *s)
{
    loop_forces(s, s->mode, s->d, s->y, &s->u, &s->F);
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

/* One step of the run's method from (s->y, s->k1); the error norm (0 for RK4). */
static double method_step(loop_t *s, int mode, double d, double t, double h, double *y1,
                          double *k_end, dense_t *q)
{
    if (s->method == SIPC_NOC3_CLOSED_LOOP_RK4) {
        rk4_step(s, mode, d, t, s->y, s->k1, h, y1, k_end, q);
        return 0.0;
    }
    if (s->method == SIPC_NOC3_CLOSED_LOOP_DOP853)
        return dop853_step(s, mode, d, t, s->y, s->k1, h, y1, k_end, q);
    if (s->method == SIPC_NOC3_CLOSED_LOOP_RODAS4)
        return rodas4_step(s, mode, d, t, s->y, s->k1, h, y1, k_end, q);
    return dopri5_step(s, mode, d, t, s->y, s->k1, h, y1, k_end, q);
}

/* Integrate s up to t_stop (see the header); rows to o if not NULL. */
static int integrate(loop_t *s, double t_stop, output_t *o)
{
    double y1[NY], k7[NY];
    dense_t q;
    if (s->status == SIPC_NOC3_CLOSED_LOOP_OK && !within_bound(s, s->y)) s->status = SIPC_NOC3_CLOSED_LOOP_DIVERGED;
    while (s->status == SIPC_NOC3_CLOSED_LOOP_OK && s->t < t_stop) {
        if (s->n_steps + s->n_rejected >= s->max_steps) {
            s->status = SIPC_NOC3_CLOSED_LOOP_MAX_STEPS;
            break;
        }
        const double t = s->t;
        const double d = disturbance_at(s, t);
        if (d != s->d) { /* a breakpoint of the pulse: the input jumped */
            s->d = d;
            if (s->mode == STUCK) {
                const int m = at_rest_mode(s, d, s->y);
                if (m != STUCK) record_switch(s, m);
                if (s->status != SIPC_NOC3_CLOSED_LOOP_OK) break;
            }
        }
        if (!s->k1_valid || s->k1_d != d) {
            closed_loop(s, s->mode, d, s->y, s->k1, NULL, NULL);
            s->k1_valid = 1;
            s->k1_d = d;
        }
        if (s->friction == FRICTION_LUGRE && s->y[IV] == 0.0) {
            /* At v = 0 both signs of |v| give the same ydot: move the way the cart accelerates. */
            s->mode = s->k1[IV] >= 0.0 ? FORWARD : BACKWARD;
        }
        const int mode = s->mode;
        const double end = segment_end(s, t, t_stop);
        const int rk4 = s->method == SIPC_NOC3_CLOSED_LOOP_RK4, dp8 = s->method == SIPC_NOC3_CLOSED_LOOP_DOP853;
        const int ros = s->method == SIPC_NOC3_CLOSED_LOOP_RODAS4;
        double h = s->h;
        if (!rk4 && h <= 0.0)
            h = initial_step(s, mode, d, s->y, s->k1, s->h_max, dp8 ? 8 : ros ? 4 : 5);
        if (dp8 && s->friction == FRICTION_LUGRE) {
            /* DOP853's 7th-order interpolant loses accuracy on the stiff bristle mode long
             * before its step ends do (3e-6 on a 10 ms grid at rtol 1e-7 while the step ends
             * err 7e-9, docs/benchmarks.md): h rate <= DOP853_STIFF_CAP, rate = sigma0 |v| / h(v)
             * the bristle relaxation rate at the step's start (DOP853's real stability interval
             * reaches about 6). */
            const double v = s->y[IV], rate = s->SIGMA0 * fabs(v) / stribeck(s, v);
            if (rate * h > DOP853_STIFF_CAP) h = DOP853_STIFF_CAP / rate;
        }
        if (!rk4 && !(h > 10.0 * EPS * fabs(t))) {
            /* Hairer's test (0.1 h <= |t| uround: the clock cannot resolve the step), which
             * also stops h = 0 or NaN: a starting step of 0 (a pulse of 1e300 N overflows the
             * derivative norm) was accepted as a step of no length and asked for again, for
             * ever, since a step that does not advance t is not counted in the budget. */
            s->status = SIPC_NOC3_CLOSED_LOOP_STEP_TOO_SMALL;
            break;
        }
        int last = 0;
        if (t + h * (1.0 + 1e-6) >= end) {
            h = end - t;
            last = 1;
        }
        const double err = method_step(s, mode, d, t, h, y1, k7, &q);
        if (!rk4) {
            /* Hairer's controllers, safety 0.9: DOPRI5 PI, beta = 0.04, h_new / h in [0.2, 10]
             * (dopri5.f defaults); DOP853 I, beta = 0, h_new / h in [0.333, 6] (dop853.f);
             * RODAS4 I, err^(1/4), h_new / h in [0.2, 6] (rodas.f). */
            /* err^a as exp(a log err): one log and one exp a step instead of two pows. */
            const double log_err = log(err);
            const double fac11 = exp((dp8 ? 0.125 : ros ? 0.25 : 0.17) * log_err);
            const double fac_max = dp8 ? 1.0 / 0.333 : 5.0;
            const double fac_min = dp8 || ros ? 1.0 / 6.0 : 0.1;
            if (!(err <= 1.0)) {
                const double shrink = (err == err) ? smaller(fac_max, fac11 / 0.9) : 10.0;
                s->h = h / shrink;
                s->n_rejected++;
                s->rejected_last = 1;
                if (s->h < 16.0 * EPS * larger(1.0, fabs(t))) s->status = SIPC_NOC3_CLOSED_LOOP_STEP_TOO_SMALL;
                continue;
            }
            double fac = dp8 || ros ? fac11 : exp(0.17 * log_err - 0.04 * s->log_err_old);
            fac = larger(fac_min, smaller(fac_max, fac / 0.9));
            double h_new = smaller(h / fac, s->h_max);
            if (s->rejected_last) h_new = smaller(h_new, h);
            s->rejected_last = 0;
            s->log_err_old = larger(log_err, log(1e-4));
            if (!last || h_new < s->h) s->h = h_new; /* a step cut by a breakpoint keeps h */
        }
        double t1 = last ? end : t + h;
        if (!within_bound(s, y1)) {
            s->status = SIPC_NOC3_CLOSED_LOOP_DIVERGED;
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
        if (fired == EV_FALL) {
            s->status = SIPC_NOC3_CLOSED_LOOP_FELL;
            s->t_fall = t1;
        } else if (fired == EV_SLIP_END && s->friction == FRICTION_LUGRE) {
            record_reversal(s, -mode);
        } else if (fired == EV_SLIP_END) {
            record_switch(s, at_rest_mode(s, d, s->y));
        } else if (fired == EV_BREAK_FORWARD) {
            record_switch(s, FORWARD);
        } else if (fired == EV_BREAK_BACKWARD) {
            record_switch(s, BACKWARD);
        } else if (s->friction == FRICTION_LUGRE && mode * s->y[IV] < 0.0) {
            /* reversed within a step that started at rest: follow the velocity */
            s->mode = -mode;
            s->k1_valid = 0;
            s->n_switches++;
        }
    }
    update_outputs(s);
    return s->status;
}

/* -------------------------------------------------------------------------- interface */

static int finite_array(const double *v, int n)
{
    for (int i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static int check_friction(int model, const double *fp)
{
    if (model == FRICTION_NONE) return 1;
    if (model < FRICTION_NONE || model > FRICTION_LUGRE || fp == NULL) return 0;
    if (!finite_array(fp, SIPC_NOC3_CLOSED_LOOP_N_FP)) return 0;
    const int fc = SIPC_NOC3_CLOSED_LOOP_FP_FC, fs = SIPC_NOC3_CLOSED_LOOP_FP_FS, vs = SIPC_NOC3_CLOSED_LOOP_FP_VS, fv = SIPC_NOC3_CLOSED_LOOP_FP_FV;
    if (fp[fc] < 0.0 || fp[fv] < 0.0) return 0;
    if (model == FRICTION_CLASSIC) return 1;
    if (fp[fs] < fp[fc] || !(fp[vs] > 0.0)) return 0;
    if (model == FRICTION_EXPONENTIAL) return 1;
    return fp[fc] > 0.0 && fp[SIPC_NOC3_CLOSED_LOOP_FP_SIGMA0] > 0.0 && fp[SIPC_NOC3_CLOSED_LOOP_FP_SIGMA1] >= 0.0;
}

int sipc_noc3_closed_loop_init(sipc_noc3_closed_loop_t *s, const double *y0, const double *plant_p, int friction_model,
                const double *friction_p, const double *disturbance, double saturation,
                int method, double rtol, double atol, double h)
{
    if (s == NULL) return SIPC_NOC3_CLOSED_LOOP_BAD_INPUT;
    memset(s, 0, sizeof *s);
    s->status = SIPC_NOC3_CLOSED_LOOP_BAD_INPUT;
    if (y0 == NULL || plant_p == NULL || !finite_array(y0, NY) || !finite_array(plant_p, 4))
        return s->status;
    for (int i = 0; i < 4; ++i)
        if (!(plant_p[i] > 0.0)) return s->status;
    if (!check_friction(friction_model, friction_p)) return s->status;
    if (disturbance != NULL &&
        (!finite_array(disturbance, 3) || disturbance[0] < 0.0 || !(disturbance[1] > disturbance[0])))
        return s->status;
    if (isnan(saturation)) return s->status;
    if (method == SIPC_NOC3_CLOSED_LOOP_RK4) {
        if (!(h > 0.0 && isfinite(h))) return s->status;
    } else if (method == SIPC_NOC3_CLOSED_LOOP_DOPRI5 || method == SIPC_NOC3_CLOSED_LOOP_DOP853 || method == SIPC_NOC3_CLOSED_LOOP_RODAS4) {
        if (!(rtol >= SIPC_NOC3_CLOSED_LOOP_RTOL_MIN && rtol <= SIPC_NOC3_CLOSED_LOOP_RTOL_MAX && atol >= SIPC_NOC3_CLOSED_LOOP_ATOL_MIN &&
              atol <= SIPC_NOC3_CLOSED_LOOP_ATOL_MAX) || isnan(h))
            return s->status;
    } else {
        return s->status;
    }
    memcpy(s->p, plant_p, sizeof s->p);
    s->friction = friction_model;
    if (friction_p != NULL && friction_model != FRICTION_NONE)
        memcpy(s->fp, friction_p, sizeof s->fp);
    if (disturbance != NULL) memcpy(s->pulse, disturbance, sizeof s->pulse);
    s->inv_vs = 1.0 / s->VS;
    s->saturation = isfinite(saturation) ? saturation : 0.0;
    s->method = method;
    s->rtol = rtol;
    s->atol = atol;
    s->h = method == SIPC_NOC3_CLOSED_LOOP_RK4 ? h : 0.0;
    s->h_max = (method != SIPC_NOC3_CLOSED_LOOP_RK4 && h > 0.0) ? h : INFINITY;
    s->max_steps = SIPC_NOC3_CLOSED_LOOP_MAX_STEPS_DEFAULT;
    s->bound = SIPC_NOC3_CLOSED_LOOP_BOUND;
    s->t = 0.0;
    memcpy(s->y, y0, sizeof s->y);
    s->t_fall = -1.0;
    s->log_err_old = log(1e-4);
    s->d = disturbance_at(s, 0.0);
    s->status = SIPC_NOC3_CLOSED_LOOP_OK;
    if (is_static(s)) {
        const double v = s->y[IV];
        s->mode = v > 0.0 ? FORWARD : v < 0.0 ? BACKWARD : at_rest_mode(s, s->d, s->y);
    } else if (s->friction == FRICTION_LUGRE) {
        s->mode = s->y[IV] < 0.0 ? BACKWARD : FORWARD; /* at rest: set by the first step */
    } else {
        s->mode = CONTINUOUS;
    }
    if (!within_bound(s, s->y)) {
        s->status = SIPC_NOC3_CLOSED_LOOP_DIVERGED; /* nothing to integrate: the forces there stay 0 */
        return s->status;
    }
    if (fabs(s->y[ITH]) >= HALF_PI) {
        s->status = SIPC_NOC3_CLOSED_LOOP_FELL;
        s->t_fall = 0.0;
    }
    update_outputs(s);
    return s->status;
}

int sipc_noc3_closed_loop_step(sipc_noc3_closed_loop_t *s, double dt)
{
    if (s == NULL) return SIPC_NOC3_CLOSED_LOOP_BAD_INPUT;
    if (s->status != SIPC_NOC3_CLOSED_LOOP_OK) return s->status;
    if (!(dt > 0.0 && isfinite(dt))) return SIPC_NOC3_CLOSED_LOOP_BAD_INPUT;
    return integrate(s, s->t + dt, NULL);
}

int sipc_noc3_closed_loop_simulate(const double *y0, const double *plant_p, int friction_model,
                    const double *friction_p, const double *disturbance, double saturation,
                    double t_final, int method, double rtol, double atol, double h,
                    double bound, double out_step, double *out_t, double *out_x,
                    double *out_u, double *out_F, int max_out, int *n_out, double *t_end,
                    double *y_end, long *counts)
{
    sipc_noc3_closed_loop_t s;
    output_t o;
    int status = sipc_noc3_closed_loop_init(&s, y0, plant_p, friction_model, friction_p, disturbance,
                             saturation, method, rtol, atol, h);
    if (n_out) *n_out = 0;
    if (status == SIPC_NOC3_CLOSED_LOOP_BAD_INPUT || !(t_final > 0.0 && isfinite(t_final)) || isnan(out_step)
        || max_out < 0 || !(bound > 0.0))
        return SIPC_NOC3_CLOSED_LOOP_BAD_INPUT;
    /* the grid's last index, cast only once it is known to fit (1e9 rows at most) */
    if (out_step > 0.0 && !(t_final / out_step <= SIPC_NOC3_CLOSED_LOOP_MAX_GRID)) return SIPC_NOC3_CLOSED_LOOP_BAD_INPUT;
    s.bound = bound;
    if (!within_bound(&s, s.y)) {
        s.status = status = SIPC_NOC3_CLOSED_LOOP_DIVERGED;
    } else if (status == SIPC_NOC3_CLOSED_LOOP_DIVERGED) { /* init judged y0 by the default bound */
        s.status = status = SIPC_NOC3_CLOSED_LOOP_OK;
        if (fabs(s.y[ITH]) >= HALF_PI) {
            s.status = status = SIPC_NOC3_CLOSED_LOOP_FELL;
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
        counts[SIPC_NOC3_CLOSED_LOOP_COUNT_STEPS] = s.n_steps;
        counts[SIPC_NOC3_CLOSED_LOOP_COUNT_REJECTED] = s.n_rejected;
        counts[SIPC_NOC3_CLOSED_LOOP_COUNT_RHS] = s.n_rhs;
        counts[SIPC_NOC3_CLOSED_LOOP_COUNT_SWITCHES] = s.n_switches;
        counts[SIPC_NOC3_CLOSED_LOOP_COUNT_DENSE] = s.n_dense;
    }
    return status;
}

int sipc_noc3_closed_loop_linearize(const double *y, const double *plant_p, int friction_model,
                     const double *friction_p, double saturation, int mode, double d,
                     double *ydot, double *J)
{
    sipc_noc3_closed_loop_t s;
    const int status = sipc_noc3_closed_loop_init(&s, y, plant_p, friction_model, friction_p, NULL, saturation,
                                   SIPC_NOC3_CLOSED_LOOP_DOPRI5, SIPC_NOC3_CLOSED_LOOP_RTOL_MAX, SIPC_NOC3_CLOSED_LOOP_ATOL_MAX, 0.0);
    if (status == SIPC_NOC3_CLOSED_LOOP_BAD_INPUT || ydot == NULL || !isfinite(d)) return SIPC_NOC3_CLOSED_LOOP_BAD_INPUT;
    if (friction_model == FRICTION_NONE) {
        mode = CONTINUOUS;
    } else if (!(mode == FORWARD || mode == BACKWARD || (is_static(&s) && mode == STUCK))) {
        return SIPC_NOC3_CLOSED_LOOP_BAD_INPUT;
    }
    closed_loop(&s, mode, d, y, ydot, NULL, NULL);
    if (J != NULL) {
        double M[NY][NY];
        jacobian(&s, mode, d, y, M);
        memcpy(J, M, sizeof M);
        if (!finite_array(J, NY * NY)) return SIPC_NOC3_CLOSED_LOOP_NOT_FINITE;
    }
    return finite_array(ydot, NY) ? SIPC_NOC3_CLOSED_LOOP_OK : SIPC_NOC3_CLOSED_LOOP_NOT_FINITE;
}
