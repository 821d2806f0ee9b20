/* sipc_noc3: polynomial state feedback u = u(x), degree 3.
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
#include "sipc_noc3.h"

void sipc_noc3(const double *x, double *u)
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
