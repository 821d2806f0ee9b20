/* sipc_noc5: polynomial state feedback u = u(x), degree 5.
 *
 * generator:  synth.emit.c.controller_c
 * versions:   hjb-synth 0.1.0, sympy 1.14.0, casadi 3.8.2, numpy 2.4.6, scipy 1.17.1
 * plant:      sipc
 * states:     x = [X, theta, Xdot, thetadot]
 * inputs:     u = [u]
 * parameters: M1 = 0.815, M2 = 0.21, l = 0.305, g = 9.81
 * Q:          [1.0, 0.0, 0.0, 0.0; 0.0, 1.0, 0.0, 0.0; 0.0, 0.0, 1.0, 0.0; 0.0, 0.0, 0.0, 1.0]
 * R:          [1.0]
 * degree:     5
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
 *       - 0.00130094*Xdot*thetadot^2 + 0.0154194*thetadot^3 + 6.38706e-06*X^4*theta
 *       + 1.94008e-05*X^3*theta^2 - 0.00131182*X^2*theta^3 - 0.00985072*X*theta^4
 *       + 3.79739*theta^5 + 2.67008e-07*X^4*Xdot + 6.38113e-05*X^3*theta*Xdot
 *       + 0.000224787*X^2*theta^2*Xdot - 0.00761482*X*theta^3*Xdot - 0.0381905*theta^4*Xdot
 *       + 2.6513e-06*X^3*Xdot^2 + 0.000240708*X^2*theta*Xdot^2 + 0.000720343*X*theta^2*Xdot^2
 *       - 0.0103406*theta^3*Xdot^2 + 9.85337e-06*X^2*Xdot^3 + 0.000406899*X*theta*Xdot^3
 *       + 0.000711736*theta^2*Xdot^3 + 1.62601e-05*X*Xdot^4 + 0.000260433*theta*Xdot^4
 *       + 1.00662e-05*Xdot^5 + 1.19592e-06*X^4*thetadot - 1.16865e-05*X^3*theta*thetadot
 *       - 0.000605361*X^2*theta^2*thetadot + 0.00845176*X*theta^3*thetadot
 *       + 2.74934*theta^4*thetadot + 1.21093e-05*X^3*Xdot*thetadot
 *       - 4.12251e-05*X^2*theta*Xdot*thetadot - 0.00294511*X*theta^2*Xdot*thetadot
 *       + 0.00889216*theta^3*Xdot*thetadot + 4.6342e-05*X^2*Xdot^2*thetadot
 *       + 7.61781e-06*X*theta*Xdot^2*thetadot - 0.00360474*theta^2*Xdot^2*thetadot
 *       + 7.94397e-05*X*Xdot^3*thetadot + 9.53629e-05*theta*Xdot^3*thetadot
 *       + 5.14784e-05*Xdot^4*thetadot + 1.549e-06*X^3*thetadot^2
 *       + 5.88155e-05*X^2*theta*thetadot^2 - 0.0095283*X*theta^2*thetadot^2
 *       + 0.479838*theta^3*thetadot^2 + 1.5445e-05*X^2*Xdot*thetadot^2
 *       + 0.000218087*X*theta*Xdot*thetadot^2 - 0.0193936*theta^2*Xdot*thetadot^2
 *       + 4.76672e-05*X*Xdot^2*thetadot^2 + 0.000201849*theta*Xdot^2*thetadot^2
 *       + 4.70253e-05*Xdot^3*thetadot^2 + 6.65589e-06*X^2*thetadot^3
 *       - 0.000588601*X*theta*thetadot^3 + 0.00225394*theta^2*thetadot^3
 *       + 3.07786e-05*X*Xdot*thetadot^3 - 0.0010361*theta*Xdot*thetadot^3
 *       + 3.67306e-05*Xdot^2*thetadot^3 + 8.4428e-07*X*thetadot^4 - 0.00169629*theta*thetadot^4
 *       + 1.02189e-05*Xdot*thetadot^4 - 4.53109e-05*thetadot^5
 */
#include "sipc_noc5.h"

void sipc_noc5(const double *x, double *u)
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
    const double m_X3 = m_X2 * X;  /* X^3 */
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

    /* degree-4 monomials */
    const double m_X4 = m_X3 * X;  /* X^4 */
    const double m_X3_theta = m_X3 * theta;  /* X^3*theta */
    const double m_X2_theta2 = m_X2_theta * theta;  /* X^2*theta^2 */
    const double m_X_theta3 = m_X_theta2 * theta;  /* X*theta^3 */
    const double m_theta4 = m_theta3 * theta;  /* theta^4 */
    const double m_X3_Xdot = m_X3 * Xdot;  /* X^3*Xdot */
    const double m_X2_theta_Xdot = m_X2_theta * Xdot;  /* X^2*theta*Xdot */
    const double m_X_theta2_Xdot = m_X_theta2 * Xdot;  /* X*theta^2*Xdot */
    const double m_theta3_Xdot = m_theta3 * Xdot;  /* theta^3*Xdot */
    const double m_X2_Xdot2 = m_X2_Xdot * Xdot;  /* X^2*Xdot^2 */
    const double m_X_theta_Xdot2 = m_X_theta_Xdot * Xdot;  /* X*theta*Xdot^2 */
    const double m_theta2_Xdot2 = m_theta2_Xdot * Xdot;  /* theta^2*Xdot^2 */
    const double m_X_Xdot3 = m_X_Xdot2 * Xdot;  /* X*Xdot^3 */
    const double m_theta_Xdot3 = m_theta_Xdot2 * Xdot;  /* theta*Xdot^3 */
    const double m_Xdot4 = m_Xdot3 * Xdot;  /* Xdot^4 */
    const double m_X3_thetadot = m_X3 * thetadot;  /* X^3*thetadot */
    const double m_X2_theta_thetadot = m_X2_theta * thetadot;  /* X^2*theta*thetadot */
    const double m_X_theta2_thetadot = m_X_theta2 * thetadot;  /* X*theta^2*thetadot */
    const double m_theta3_thetadot = m_theta3 * thetadot;  /* theta^3*thetadot */
    const double m_X2_Xdot_thetadot = m_X2_Xdot * thetadot;  /* X^2*Xdot*thetadot */
    const double m_X_theta_Xdot_thetadot = m_X_theta_Xdot * thetadot;  /* X*theta*Xdot*thetadot */
    const double m_theta2_Xdot_thetadot = m_theta2_Xdot * thetadot;  /* theta^2*Xdot*thetadot */
    const double m_X_Xdot2_thetadot = m_X_Xdot2 * thetadot;  /* X*Xdot^2*thetadot */
    const double m_theta_Xdot2_thetadot = m_theta_Xdot2 * thetadot;  /* theta*Xdot^2*thetadot */
    const double m_Xdot3_thetadot = m_Xdot3 * thetadot;  /* Xdot^3*thetadot */
    const double m_X2_thetadot2 = m_X2_thetadot * thetadot;  /* X^2*thetadot^2 */
    const double m_X_theta_thetadot2 = m_X_theta_thetadot * thetadot;  /* X*theta*thetadot^2 */
    const double m_theta2_thetadot2 = m_theta2_thetadot * thetadot;  /* theta^2*thetadot^2 */
    const double m_X_Xdot_thetadot2 = m_X_Xdot_thetadot * thetadot;  /* X*Xdot*thetadot^2 */
    const double m_theta_Xdot_thetadot2 = m_theta_Xdot_thetadot * thetadot;  /* theta*Xdot*thetadot^2 */
    const double m_Xdot2_thetadot2 = m_Xdot2_thetadot * thetadot;  /* Xdot^2*thetadot^2 */
    const double m_X_thetadot3 = m_X_thetadot2 * thetadot;  /* X*thetadot^3 */
    const double m_theta_thetadot3 = m_theta_thetadot2 * thetadot;  /* theta*thetadot^3 */
    const double m_Xdot_thetadot3 = m_Xdot_thetadot2 * thetadot;  /* Xdot*thetadot^3 */
    const double m_thetadot4 = m_thetadot3 * thetadot;  /* thetadot^4 */

    /* degree-5 monomials */
    const double m_X4_theta = m_X4 * theta;  /* X^4*theta */
    const double m_X3_theta2 = m_X3_theta * theta;  /* X^3*theta^2 */
    const double m_X2_theta3 = m_X2_theta2 * theta;  /* X^2*theta^3 */
    const double m_X_theta4 = m_X_theta3 * theta;  /* X*theta^4 */
    const double m_theta5 = m_theta4 * theta;  /* theta^5 */
    const double m_X4_Xdot = m_X4 * Xdot;  /* X^4*Xdot */
    const double m_X3_theta_Xdot = m_X3_theta * Xdot;  /* X^3*theta*Xdot */
    const double m_X2_theta2_Xdot = m_X2_theta2 * Xdot;  /* X^2*theta^2*Xdot */
    const double m_X_theta3_Xdot = m_X_theta3 * Xdot;  /* X*theta^3*Xdot */
    const double m_theta4_Xdot = m_theta4 * Xdot;  /* theta^4*Xdot */
    const double m_X3_Xdot2 = m_X3_Xdot * Xdot;  /* X^3*Xdot^2 */
    const double m_X2_theta_Xdot2 = m_X2_theta_Xdot * Xdot;  /* X^2*theta*Xdot^2 */
    const double m_X_theta2_Xdot2 = m_X_theta2_Xdot * Xdot;  /* X*theta^2*Xdot^2 */
    const double m_theta3_Xdot2 = m_theta3_Xdot * Xdot;  /* theta^3*Xdot^2 */
    const double m_X2_Xdot3 = m_X2_Xdot2 * Xdot;  /* X^2*Xdot^3 */
    const double m_X_theta_Xdot3 = m_X_theta_Xdot2 * Xdot;  /* X*theta*Xdot^3 */
    const double m_theta2_Xdot3 = m_theta2_Xdot2 * Xdot;  /* theta^2*Xdot^3 */
    const double m_X_Xdot4 = m_X_Xdot3 * Xdot;  /* X*Xdot^4 */
    const double m_theta_Xdot4 = m_theta_Xdot3 * Xdot;  /* theta*Xdot^4 */
    const double m_Xdot5 = m_Xdot4 * Xdot;  /* Xdot^5 */
    const double m_X4_thetadot = m_X4 * thetadot;  /* X^4*thetadot */
    const double m_X3_theta_thetadot = m_X3_theta * thetadot;  /* X^3*theta*thetadot */
    const double m_X2_theta2_thetadot = m_X2_theta2 * thetadot;  /* X^2*theta^2*thetadot */
    const double m_X_theta3_thetadot = m_X_theta3 * thetadot;  /* X*theta^3*thetadot */
    const double m_theta4_thetadot = m_theta4 * thetadot;  /* theta^4*thetadot */
    const double m_X3_Xdot_thetadot = m_X3_Xdot * thetadot;  /* X^3*Xdot*thetadot */
    const double m_X2_theta_Xdot_thetadot = m_X2_theta_Xdot * thetadot;  /* X^2*theta*Xdot*thetadot */
    const double m_X_theta2_Xdot_thetadot = m_X_theta2_Xdot * thetadot;  /* X*theta^2*Xdot*thetadot */
    const double m_theta3_Xdot_thetadot = m_theta3_Xdot * thetadot;  /* theta^3*Xdot*thetadot */
    const double m_X2_Xdot2_thetadot = m_X2_Xdot2 * thetadot;  /* X^2*Xdot^2*thetadot */
    const double m_X_theta_Xdot2_thetadot = m_X_theta_Xdot2 * thetadot;  /* X*theta*Xdot^2*thetadot */
    const double m_theta2_Xdot2_thetadot = m_theta2_Xdot2 * thetadot;  /* theta^2*Xdot^2*thetadot */
    const double m_X_Xdot3_thetadot = m_X_Xdot3 * thetadot;  /* X*Xdot^3*thetadot */
    const double m_theta_Xdot3_thetadot = m_theta_Xdot3 * thetadot;  /* theta*Xdot^3*thetadot */
    const double m_Xdot4_thetadot = m_Xdot4 * thetadot;  /* Xdot^4*thetadot */
    const double m_X3_thetadot2 = m_X3_thetadot * thetadot;  /* X^3*thetadot^2 */
    const double m_X2_theta_thetadot2 = m_X2_theta_thetadot * thetadot;  /* X^2*theta*thetadot^2 */
    const double m_X_theta2_thetadot2 = m_X_theta2_thetadot * thetadot;  /* X*theta^2*thetadot^2 */
    const double m_theta3_thetadot2 = m_theta3_thetadot * thetadot;  /* theta^3*thetadot^2 */
    const double m_X2_Xdot_thetadot2 = m_X2_Xdot_thetadot * thetadot;  /* X^2*Xdot*thetadot^2 */
    const double m_X_theta_Xdot_thetadot2 = m_X_theta_Xdot_thetadot * thetadot;  /* X*theta*Xdot*thetadot^2 */
    const double m_theta2_Xdot_thetadot2 = m_theta2_Xdot_thetadot * thetadot;  /* theta^2*Xdot*thetadot^2 */
    const double m_X_Xdot2_thetadot2 = m_X_Xdot2_thetadot * thetadot;  /* X*Xdot^2*thetadot^2 */
    const double m_theta_Xdot2_thetadot2 = m_theta_Xdot2_thetadot * thetadot;  /* theta*Xdot^2*thetadot^2 */
    const double m_Xdot3_thetadot2 = m_Xdot3_thetadot * thetadot;  /* Xdot^3*thetadot^2 */
    const double m_X2_thetadot3 = m_X2_thetadot2 * thetadot;  /* X^2*thetadot^3 */
    const double m_X_theta_thetadot3 = m_X_theta_thetadot2 * thetadot;  /* X*theta*thetadot^3 */
    const double m_theta2_thetadot3 = m_theta2_thetadot2 * thetadot;  /* theta^2*thetadot^3 */
    const double m_X_Xdot_thetadot3 = m_X_Xdot_thetadot2 * thetadot;  /* X*Xdot*thetadot^3 */
    const double m_theta_Xdot_thetadot3 = m_theta_Xdot_thetadot2 * thetadot;  /* theta*Xdot*thetadot^3 */
    const double m_Xdot2_thetadot3 = m_Xdot2_thetadot2 * thetadot;  /* Xdot^2*thetadot^3 */
    const double m_X_thetadot4 = m_X_thetadot3 * thetadot;  /* X*thetadot^4 */
    const double m_theta_thetadot4 = m_theta_thetadot3 * thetadot;  /* theta*thetadot^4 */
    const double m_Xdot_thetadot4 = m_Xdot_thetadot3 * thetadot;  /* Xdot*thetadot^4 */
    const double m_thetadot5 = m_thetadot4 * thetadot;  /* thetadot^5 */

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
        + 0.015419447521049871 * m_thetadot3
        /* degree 5 */
        + 6.387064599232432e-06 * m_X4_theta
        + 1.9400762645418372e-05 * m_X3_theta2
        - 0.0013118189660082204 * m_X2_theta3
        - 0.009850723359402066 * m_X_theta4
        + 3.7973928873470255 * m_theta5
        + 2.6700831906927e-07 * m_X4_Xdot
        + 6.381132929865525e-05 * m_X3_theta_Xdot
        + 0.0002247867185274659 * m_X2_theta2_Xdot
        - 0.00761482126199537 * m_X_theta3_Xdot
        - 0.03819048134223742 * m_theta4_Xdot
        + 2.6513016390632264e-06 * m_X3_Xdot2
        + 0.00024070822112059147 * m_X2_theta_Xdot2
        + 0.0007203431316773784 * m_X_theta2_Xdot2
        - 0.010340584887863406 * m_theta3_Xdot2
        + 9.853369631265281e-06 * m_X2_Xdot3
        + 0.0004068985539622586 * m_X_theta_Xdot3
        + 0.00071173550440488 * m_theta2_Xdot3
        + 1.6260096969760685e-05 * m_X_Xdot4
        + 0.000260433151968101 * m_theta_Xdot4
        + 1.006621983751447e-05 * m_Xdot5
        + 1.1959235444504802e-06 * m_X4_thetadot
        - 1.1686516827507103e-05 * m_X3_theta_thetadot
        - 0.0006053608721280271 * m_X2_theta2_thetadot
        + 0.008451764920939535 * m_X_theta3_thetadot
        + 2.7493407462169572 * m_theta4_thetadot
        + 1.2109347638416208e-05 * m_X3_Xdot_thetadot
        - 4.122510794035402e-05 * m_X2_theta_Xdot_thetadot
        - 0.002945106917860685 * m_X_theta2_Xdot_thetadot
        + 0.008892159426367768 * m_theta3_Xdot_thetadot
        + 4.6341979270636236e-05 * m_X2_Xdot2_thetadot
        + 7.617809766934099e-06 * m_X_theta_Xdot2_thetadot
        - 0.0036047433551372413 * m_theta2_Xdot2_thetadot
        + 7.943968590088238e-05 * m_X_Xdot3_thetadot
        + 9.536287410554927e-05 * m_theta_Xdot3_thetadot
        + 5.147839506301186e-05 * m_Xdot4_thetadot
        + 1.5489998292763934e-06 * m_X3_thetadot2
        + 5.881551629383369e-05 * m_X2_theta_thetadot2
        - 0.009528304954685962 * m_X_theta2_thetadot2
        + 0.47983780844515733 * m_theta3_thetadot2
        + 1.544498177418309e-05 * m_X2_Xdot_thetadot2
        + 0.00021808672135408566 * m_X_theta_Xdot_thetadot2
        - 0.019393621912656867 * m_theta2_Xdot_thetadot2
        + 4.7667238682642637e-05 * m_X_Xdot2_thetadot2
        + 0.00020184916080503353 * m_theta_Xdot2_thetadot2
        + 4.7025287379767814e-05 * m_Xdot3_thetadot2
        + 6.6558867186851645e-06 * m_X2_thetadot3
        - 0.0005886013407981197 * m_X_theta_thetadot3
        + 0.0022539432559541203 * m_theta2_thetadot3
        + 3.077857225691281e-05 * m_X_Xdot_thetadot3
        - 0.0010361028947945931 * m_theta_Xdot_thetadot3
        + 3.673062600654996e-05 * m_Xdot2_thetadot3
        + 8.442800269929395e-07 * m_X_thetadot4
        - 0.0016962873078197934 * m_theta_thetadot4
        + 1.0218890616502767e-05 * m_Xdot_thetadot4
        - 4.531093441855893e-05 * m_thetadot5;
}
