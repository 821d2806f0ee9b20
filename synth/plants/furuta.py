"""Rotary inverted pendulum (Furuta pendulum): the Quanser QUBE-Servo 2 with its pendulum module.

State ``x = [theta, alpha, thetadot, alphadot]``: the arm angle about the motor axis, the
pendulum angle about the arm axis (``alpha = 0`` upright), their rates. Input ``Vm``, the motor
voltage, through the DC-motor model with the armature inductance neglected (its electrical time
constant, 0.14 ms, is far below the mechanical ones): ``tau = kt (Vm - km thetadot) / Rm``.
The arm-joint contact ``arm`` (sliding velocity ``thetadot``) takes a friction torque ``T``
entering as ``tau - T``; the pendulum-joint contact ``pendulum`` (sliding velocity
``alphadot``) a friction torque ``Tp`` entering beside the pendulum's viscous damping,
``-Dp alphadot - Tp``. Both are 0 in the design model: the published ``Dr``, ``Dp`` are in it.

Lagrange's equations of the arm (a slender rod about its end, with the motor rotor and the
module hub) and the pendulum (a slender rod about its end), ``lp = Lp / 2``,
``Jp = mp Lp^2 / 12`` (about the pendulum's centre of mass), ``Ja = Jp + mp lp^2`` (about its
pivot), ``J0 = Jm + Jh + mr Lr^2 / 3 + mp Lr^2``, ``b = mp Lr lp``:

    (J0 + Ja sin^2 a) theta'' - b cos a alpha'' + 2 Ja sin a cos a theta' alpha' + b sin a alpha'^2
        = tau - Dr theta' - T
    -b cos a theta'' + Ja alpha'' - Ja sin a cos a theta'^2 - mp g lp sin a = -Dp alpha' - Tp

(the form of the QUBE-Servo 2 rotary-pendulum workbook, with the pendulum's own inertia ``Jp
sin^2 a`` kept in the arm's term). Parameters, each from a published source:

- ``Rm = 8.4`` Ohm, ``kt = 0.042`` N m/A, ``km = 0.042`` V s/rad, ``Jm = 4.0e-6`` kg m^2 (motor),
  ``Jh = 0.6e-6`` kg m^2 (module attachment hub), ``mr = 0.095`` kg, ``Lr = 0.085`` m (rotary
  arm), ``mp = 0.024`` kg, ``Lp = 0.129`` m (pendulum link): Quanser, *QUBE-Servo 2 User
  Manual* (2016), Table 2.2, QUBE-Servo 2 system parameters.
- ``Dr = 0.0015`` N m s/rad, ``Dp = 0.0005`` N m s/rad (equivalent viscous damping of the arm
  and the pendulum): Quanser's QUBE-Servo 2 rotary-pendulum courseware, ``qube2_rotpen_param.m``.
- ``g = 9.81`` m/s^2, as in the same file.
"""

from __future__ import annotations

import sympy as sp

from synth.plant import Contact, Plant

__all__ = ["furuta", "QUBE_SERVO_2"]

#: The published parameters (see the module docstring for the source of each).
QUBE_SERVO_2 = {
    "Rm": 8.4,
    "kt": 0.042,
    "km": 0.042,
    "Jm": 4.0e-6,
    "Jh": 0.6e-6,
    "mr": 0.095,
    "Lr": 0.085,
    "mp": 0.024,
    "Lp": 0.129,
    "Dr": 0.0015,
    "Dp": 0.0005,
    "g": 9.81,
}

_UNITS = {
    "Rm": "Ohm", "kt": "N*m/A", "km": "V*s/rad", "Jm": "kg*m^2", "Jh": "kg*m^2", "mr": "kg",
    "Lr": "m", "mp": "kg", "Lp": "m", "Dr": "N*m*s/rad", "Dp": "N*m*s/rad", "g": "m/s^2",
}  # fmt: skip


def furuta() -> Plant:
    """The QUBE-Servo 2 rotary inverted pendulum (module docstring): a mass-matrix plant,
    voltage input, the arm- and pendulum-joint contacts, failure ``|alpha| > pi/2``."""
    theta, alpha, thetadot, alphadot = sp.symbols("theta alpha thetadot alphadot", real=True)
    Vm, T, Tp = sp.symbols("Vm T Tp", real=True)
    p = {name: sp.Symbol(name, positive=True) for name in QUBE_SERVO_2}
    Rm, kt, km, Jm, Jh, mr, Lr, mp, Lp, Dr, Dp, g = p.values()
    lp = Lp / 2
    Ja = mp * Lp**2 / 12 + mp * lp**2
    J0 = Jm + Jh + mr * Lr**2 / 3 + mp * Lr**2
    b = mp * Lr * lp
    s, c = sp.sin(alpha), sp.cos(alpha)
    tau = kt * (Vm - km * thetadot) / Rm
    mass = sp.Matrix([[J0 + Ja * s**2, -b * c], [-b * c, Ja]])
    forcing = sp.Matrix(
        [
            tau - Dr * thetadot - T - 2 * Ja * s * c * thetadot * alphadot - b * s * alphadot**2,
            -Dp * alphadot - Tp + Ja * s * c * thetadot**2 + mp * g * lp * s,
        ]
    )
    units = {sym: _UNITS[name] for name, sym in p.items()}
    units.update(
        {
            theta: "rad",
            alpha: "rad",
            thetadot: "rad/s",
            alphadot: "rad/s",
            Vm: "V",
            T: "N*m",
            Tp: "N*m",
        }
    )
    return Plant.from_mass_matrix(
        [theta, alpha],
        [thetadot, alphadot],
        mass,
        forcing,
        [Vm],
        parameters={p[name]: value for name, value in QUBE_SERVO_2.items()},
        name="furuta",
        units=units,
        contacts=[
            Contact("arm", velocity=thetadot, force=T),
            Contact("pendulum", velocity=alphadot, force=Tp),
        ],
        failure=sp.Abs(alpha) > sp.pi / 2,
    )
