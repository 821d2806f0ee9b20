"""Friction compensation (section 4 and 5 of the paper).

- :mod:`sim.compensators.anc`: the paper's adaptive noise cancellation, both readings of where
  the cancelling signal enters (``anc-signal``, ``anc-force``).
- :mod:`sim.compensators.baselines`: Coulomb + viscous feed-forward, LuGre observer
  (Canudas de Wit et al. 1995), model-free disturbance observer (``dob``).
- :mod:`sim.compensators.experiment`: identification experiment and compensated runs.
- the section-4/5 comparison table is the paper's: :mod:`hjb_paper.compensation_report`.

Each compensator plugs into :func:`sim.simulate.simulate` through its ``compensator`` hook.
"""

__all__ = ["FIGURES", "METHODS"]

#: Methods of ``sim compensate`` (``none``: the uncompensated loop, for reference).
METHODS = ("none", "anc-signal", "anc-force", "coulomb-ff", "lugre-observer", "dob")

#: Figures of a ``sim compensate`` run folder: (file name, caption), as ``sim report`` shows them.
FIGURES = (
    ("fig11_noise.png", "Fig. 11: noise signal N and its spectrum"),
    ("fig12_sns.png", "Fig. 12: SNS against N"),
    ("fig13_position.png", "Fig. 13: physical and modified cart position"),
    ("fig14_15_parameters.png", "Figs. 14-15: estimated amplitude and phase"),
)
