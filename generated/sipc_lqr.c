/* sipc_lqr: polynomial state feedback u = u(x), degree 1.
 *
 * generator:  synth.emit.c.controller_c
 * versions:   hjb-synth 0.1.0, sympy 1.14.0, casadi 3.8.2, numpy 2.4.6, scipy 1.17.1
 * plant:      sipc
 * states:     x = [X, theta, Xdot, thetadot]
 * inputs:     u = [u]
 * parameters: M1 = 0.815, M2 = 0.21, l = 0.305, g = 9.81
 * Q:          [1.0, 0.0, 0.0, 0.0; 0.0, 1.0, 0.0, 0.0; 0.0, 0.0, 1.0, 0.0; 0.0, 0.0, 0.0, 1.0]
 * R:          [1.0]
 * degree:     1
 * method:     albrekht
 * cost:       J = integral of x'Qx + u'Ru dt (no 1/2)
 *
 * Control law (coefficients rounded here, exact below):
 *   u = 1*X + 27.5618*theta + 2.13755*Xdot + 5.37761*thetadot
 */
#include "sipc_lqr.h"

void sipc_lqr(const double *x, double *u)
{
    const double X = x[0];
    const double theta = x[1];
    const double Xdot = x[2];
    const double thetadot = x[3];

    /* u[0] = u */
    u[0] =
        /* degree 1 */
        + 1.0 * X
        + 27.561753663812187 * theta
        + 2.137548571799403 * Xdot
        + 5.3776066957290025 * thetadot;
}
