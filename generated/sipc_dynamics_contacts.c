/* sipc_dynamics_contacts: plant dynamics with the contact forces, xdot = f(x, u, p, F), and the
 * failure margin g(x) (>= 0: failed).
 *
 * generator:  synth.emit.c.contact_dynamics_c
 * versions:   hjb-synth 0.1.0, sympy 1.14.0, casadi 3.8.2, numpy 2.4.6, scipy 1.17.1
 * plant:      sipc
 * states:     x = [X, theta, Xdot, thetadot]
 * inputs:     u = [u]
 * parameters: p[0] = M1 (default 0.815), p[1] = M2 (default 0.21), p[2] = l (default 0.305), p[3] = g (default 9.81)
 * contacts:   F = [F]
 */
#include "sipc_dynamics_contacts.h"

#include <math.h>

void sipc_dynamics_contacts(const double *x, const double *u, const double *p, const double *F, double *xdot)
{
    const double theta = x[1];
    const double Xdot = x[2];
    const double thetadot = x[3];
    const double u_ = u[0];
    const double M1 = p[0];
    const double M2 = p[1];
    const double l = p[2];
    const double g = p[3];
    const double F_ = F[0];

    const double inv_l = 1.0/l;
    const double t0 = sin(theta);
    const double t1 = 3*M2;
    const double t2 = 1.0/(4*M1 + M2 + pow(t0, 2)*t1);
    const double t3 = cos(theta);
    const double t4 = g*t0;
    const double t5 = pow(thetadot, 2);

    xdot[0] = Xdot;  /* dX/dt */
    xdot[1] = thetadot;  /* dtheta/dt */
    xdot[2] = t2*(-4*F_ + 4*M2*l*t0*t5 - t1*t3*t4 + 4*u_);  /* dXdot/dt */
    xdot[3] = 3*inv_l*t2*(-t3*(-F_ + M2*l*t0*t5 + u_) + t4*(M1 + M2));  /* dthetadot/dt */
}

double sipc_dynamics_contacts_failure(const double *x)
{
    const double theta = x[1];

    const double g = fabs(theta) - 1.5707963267948966;
    return g;
}
