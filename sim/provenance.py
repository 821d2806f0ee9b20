"""Provenance recorded in every output of sim: the versions of the software that made it,
and where its inputs were, without this machine's absolute paths.

``sim.versions()`` (this module's :func:`versions`) gives the versions of hjb-synth, Python,
numpy, scipy and casadi; simulation configs, sweeps, ``results.json`` and ``roa.json`` record it.
:func:`relative_paths` writes paths inside the repository relative to it; :func:`portable` is
the form a run's ``config.json`` is written in: no path that depends on the machine or the
checkout, a controller synthesised into the cache named by what it is, not where it was.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

__all__ = ["CACHED", "REPOSITORY", "portable", "relative_paths", "versions"]

#: The repository this package sits in (``sim/..``).
REPOSITORY = Path(__file__).resolve().parents[1]


def relative_paths(obj, root=REPOSITORY):
    """``obj`` (nested dicts and lists) with each absolute path string inside ``root`` made
    relative to it (POSIX form, ``"."`` for ``root`` itself); other values unchanged."""
    if isinstance(obj, dict):
        return {k: relative_paths(v, root) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [relative_paths(v, root) for v in obj]
    if isinstance(obj, str) and os.path.isabs(obj):
        try:
            return Path(obj).resolve().relative_to(Path(root).resolve()).as_posix()
        except ValueError:  # outside root
            return obj
    return obj


#: What a written config says in place of the folder of a controller synthesised on demand.
CACHED = "synthesised on demand into sim's controller cache (sim.artifacts.cache_dir)"


def portable(config: dict, root=REPOSITORY) -> dict:
    """A simulation's ``config`` (:attr:`sim.simulate.Setup.config`) as its ``config.json``
    records it: paths inside ``root`` relative to it (:func:`relative_paths`), and a controller
    synthesised on demand (``controller.synthesized``) by its specification and the sha256 of
    its coefficients file instead of its cache folder. That folder's name is a hash whose key
    covers synth's sources (:meth:`sim.artifacts.ControllerRequest.digest`) and the cache may
    be anywhere (``$HJB_CACHE``, ``~/.cache``): any edit of synth/ would change a committed
    run's config although the controller, whose coefficients file is the same bytes on any
    machine (issue 10), did not change. Its C and CasADi files' digests follow the emitters'
    formatting, so they are left out too, and so are the solver's step counts, which follow
    the last bits of libm's functions (``solver.counts``; in ``result.config`` still)."""
    out = relative_paths(config, root)
    solver = out.get("solver")
    if isinstance(solver, dict):
        # the kernel's step and right-hand-side counts follow the last bits of libm (LuGre's
        # exp): a diagnostic of the run, not a fact of the committed result
        solver.pop("counts", None)
    controller = out.get("controller")
    if not (isinstance(controller, dict) and controller.get("synthesized")):
        return out
    name = controller.get("name", "")
    controller["folder"] = CACHED
    artifacts = out.get("artifacts", {}).get("controller")
    if isinstance(artifacts, dict):
        coefficients = f"{name}.coefficients.json"
        artifacts.pop("folder", None)
        artifacts["cache"] = CACHED
        artifacts["spec"] = {
            key: controller[key]
            for key in ("plant", "name", "degree", "method", "Q", "R")
            if key in controller
        }
        artifacts["sha256"] = {
            k: v for k, v in artifacts.get("sha256", {}).items() if k == coefficients
        }
    return out


def versions() -> dict[str, str]:
    """Versions of hjb-synth, Python, numpy, scipy and casadi (``"not installed"`` if absent),
    read from the installed distributions' metadata (no import of casadi just for this; read
    once per process). A new dict each call."""
    from synth._version import __version__, package_versions

    return {
        "hjb-synth": __version__,
        "python": platform.python_version(),
        **package_versions("numpy", "scipy", "casadi"),
    }
