"""Library plants written with sympy.physics.mechanics: inputs for :meth:`synth.Plant.from_mechanics`.

Each ``*_method`` function returns ``(method, inputs, parameters, contacts)`` with the
equations formed (what a user writing a plant with sympy.physics.mechanics has); the plant
functions pass them to :meth:`synth.Plant.from_mechanics`. They derive the library's hand-written
plants a second way (bodies, frames and loads instead of the published equations): the tests
compare the two, the benchmark times synthesis from this input.
"""

from __future__ import annotations

import sympy as sp

from synth.plant import Contact, Plant
from synth.plants.dipc import BOGDANOV_2004
from synth.plants.furuta import QUBE_SERVO_2

__all__ = ["cart_pendulum", "cart_pendulum_method", "furuta_mechanics", "furuta_method"]


def cart_pendulum_method(links: int, masses=None, lengths=None, g: float = 9.8):
    """``links`` uniform rods stacked on a cart, by Lagrange's method: coordinates ``x`` and
    the absolute link angles ``theta1..`` (0 upright), input ``u`` and friction ``F`` on the
    cart as ``u - F``. Defaults: Bogdanov's DIPC (:data:`synth.plants.dipc.BOGDANOV_2004`) for
    two links; further links repeat the last link (a choice, for the benchmark)."""
    from sympy.physics import mechanics as me

    if links < 1:
        raise ValueError("a cart pendulum needs at least one link")
    b = BOGDANOV_2004
    masses = masses or [b["m0"], b["m1"]] + [b["m2"]] * (links - 1)
    lengths = lengths or [b["L1"]] + [b["L2"]] * (links - 1)
    q = me.dynamicsymbols("x " + " ".join(f"theta{i + 1}" for i in range(links)))
    u, F = me.dynamicsymbols("u F")
    m = sp.symbols(f"m0:{links + 1}", positive=True)
    L = sp.symbols(f"L1:{links + 1}", positive=True)
    gs = sp.Symbol("g", positive=True)
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    cart = O.locatenew("cart", q[0] * N.x)
    cart.set_vel(N, q[0].diff() * N.x)
    bodies = [me.Particle("cart", cart, m[0])]
    loads = [(cart, (u - F) * N.x)]
    joint = cart
    for i in range(links):
        A = N.orientnew(f"A{i + 1}", "Axis", [-q[i + 1], N.z])  # theta > 0 tips towards +x
        centre = joint.locatenew(f"G{i + 1}", L[i] / 2 * A.y)
        centre.v2pt_theory(joint, N, A)
        inertia = me.inertia(A, m[i + 1] * L[i] ** 2 / 12, 0, m[i + 1] * L[i] ** 2 / 12)
        bodies.append(me.RigidBody(f"link{i + 1}", centre, A, m[i + 1], (inertia, centre)))
        loads.append((centre, -m[i + 1] * gs * N.y))
        tip = joint.locatenew(f"P{i + 1}", L[i] * A.y)
        tip.v2pt_theory(joint, N, A)
        joint = tip
    method = me.LagrangesMethod(me.Lagrangian(N, *bodies), q, forcelist=loads, frame=N)
    method.form_lagranges_equations()
    parameters = dict(zip(m, masses, strict=True)) | dict(zip(L, lengths, strict=True))
    parameters[gs] = g
    contacts = [Contact("cart", velocity=q[0].diff(), force=F)]
    return method, [u], parameters, contacts


def cart_pendulum(links: int = 3, **kwargs) -> Plant:
    """:func:`cart_pendulum_method` as a plant (``links = 3``: the triple pendulum, 8 states)."""
    method, inputs, parameters, contacts = cart_pendulum_method(links, **kwargs)
    name = {1: "sipc_mechanics", 2: "dipc_mechanics", 3: "tipc"}.get(links, f"cart_{links}")
    return Plant.from_mechanics(method, inputs, parameters, name=name, contacts=contacts)


def furuta_method():
    """The QUBE-Servo 2 rotary pendulum (:mod:`synth.plants.furuta`) by Kane's method: the arm
    frame turns by ``theta`` about the vertical, the pendulum frame by ``alpha`` about the arm;
    speeds ``thetadot``, ``alphadot``; the motor torque ``kt (Vm - km thetadot) / Rm`` and the
    friction torque ``T`` act on the arm, viscous damping at both joints and the friction torque
    ``Tp`` at the pendulum joint (on the pendulum, its reaction on the arm)."""
    from sympy.physics import mechanics as me

    theta, alpha = me.dynamicsymbols("theta alpha")
    w, v = me.dynamicsymbols("thetadot alphadot")
    Vm, T, Tp = me.dynamicsymbols("Vm T Tp")
    p = {name: sp.Symbol(name, positive=True) for name in QUBE_SERVO_2}
    Rm, kt, km, Jm, Jh, mr, Lr, mp, Lp, Dr, Dp, g = p.values()
    N = me.ReferenceFrame("N")
    A = N.orientnew("A", "Axis", [theta, N.z])  # arm along A.x
    B = A.orientnew("B", "Axis", [alpha, A.x])  # pendulum along B.z
    A.set_ang_vel(N, w * N.z)
    B.set_ang_vel(A, v * A.x)
    O = me.Point("O")
    O.set_vel(N, 0)
    arm_centre = O.locatenew("Ga", Lr / 2 * A.x)
    arm_centre.v2pt_theory(O, N, A)
    pivot = O.locatenew("P", Lr * A.x)
    pivot.v2pt_theory(O, N, A)
    pend_centre = pivot.locatenew("Gp", Lp / 2 * B.z)
    pend_centre.v2pt_theory(pivot, N, B)
    Ir, Ip = mr * Lr**2 / 12, mp * Lp**2 / 12
    rotor = me.RigidBody("rotor", O, A, 0, (me.inertia(A, 0, 0, Jm + Jh), O))
    arm = me.RigidBody("arm", arm_centre, A, mr, (me.inertia(A, 0, Ir, Ir), arm_centre))
    pend = me.RigidBody("pendulum", pend_centre, B, mp, (me.inertia(B, Ip, Ip, 0), pend_centre))
    tau = kt * (Vm - km * w) / Rm
    loads = [
        (A, (tau - Dr * w - T) * N.z + (Dp * v + Tp) * A.x),
        (B, -(Dp * v + Tp) * A.x),
        (pend_centre, -mp * g * N.z),
    ]
    km_ = me.KanesMethod(
        N, q_ind=[theta, alpha], u_ind=[w, v], kd_eqs=[theta.diff() - w, alpha.diff() - v]
    )
    km_.kanes_equations([rotor, arm, pend], loads)
    parameters = {p[name]: value for name, value in QUBE_SERVO_2.items()}
    contacts = [Contact("arm", velocity=w, force=T), Contact("pendulum", velocity=v, force=Tp)]
    return km_, [Vm], parameters, contacts


def furuta_mechanics() -> Plant:
    """:func:`furuta_method` as a plant (state ``[theta, alpha, thetadot, alphadot]``)."""
    method, inputs, parameters, contacts = furuta_method()
    return Plant.from_mechanics(
        method, inputs, parameters, name="furuta_mechanics", contacts=contacts
    )
