"""The paper as an example: Zhang et al.'s single inverted pendulum on a cart with friction.

A package of its own, on the public API of :mod:`synth` and :mod:`sim` only (the generic
simulator imports nothing of it; ``tests/test_paper_package.py`` checks both):

- :mod:`hjb_paper.scenarios`: the paper's figures as scenario files (TOML) and their loader;
- :mod:`hjb_paper.weight_sweep`: which weights Q, R make the loops settle, fall or cycle;
- :mod:`hjb_paper.figures`: the scenarios run and drawn (figures 3-8);
- :mod:`hjb_paper.report`: ``docs/report.md``, the claims table;
- :mod:`hjb_paper.compensation_report`: the section-4/5 compensation table;
- :mod:`hjb_paper.cli`: their commands, ``sim weight-sweep``, ``sim figures``, ``sim report``
  and ``sim compensate-report``, added to ``sim`` through the entry point group
  ``sim.commands`` (``python -m hjb_paper COMMAND`` without an installed entry point).

``hjb_paper.load_scenario("fig7_noc_friction").runs()`` gives a scenario's runs as
:func:`sim.simulate` arguments (imported on first use).
"""

from __future__ import annotations

__all__ = ["load_scenario"]


def __getattr__(name: str):
    if name == "load_scenario":
        from hjb_paper.scenarios import load_scenario

        return load_scenario
    raise AttributeError(f"module 'hjb_paper' has no attribute {name!r}")
