"""The paper's defaults: its initial state and the compensation section's weights.

The paper starts every simulation from ``theta0 = 0.3488`` rad (20 degrees) with the cart at
rest at the origin (also the SIPC manifest's ``initial_state``, which the generic simulator
starts from). Its compensation section (secs. 4-5) needs a loop whose LQR and NOC3 both keep
a LuGre limit cycle. ``Q = diag(100, 1, 1, 1), R = 1`` is a weighting chosen by hand that does
(its LuGre cells in docs/report.md's weight sweep are limit cycles for both); it is not the
premise weighting of the other sections (Q = I, R = 0.1, which also keeps LuGre limit cycles
for both, 0.42 m), and it was not tuned toward the paper's 0.02 m. The generic ``sim
compensate`` has no such default (it runs the folder's generated controllers, as ``sim run``);
the main job passes these weights to it.
"""

from __future__ import annotations

__all__ = ["COMPENSATION_Q", "COMPENSATION_R", "PAPER_X0", "PAPER_X0_TEXT"]

#: ``[X, theta, Xdot, thetadot]`` at t = 0 in the paper's simulations.
PAPER_X0 = (0.0, 0.3488, 0.0, 0.0)
#: The same as a command-line value.
PAPER_X0_TEXT = ",".join(f"{v:g}" for v in PAPER_X0)
#: Diagonal of Q and R of the compensation experiments.
COMPENSATION_Q = (100.0, 1.0, 1.0, 1.0)
COMPENSATION_R = 1.0
