"""The facts of a simulated plant, read from the manifest of the folder ``synth`` wrote.

One place for what the simulator knows about a plant: its states, inputs and parameters
(names, units, defaults), its contacts (friction sites: the state that is the sliding velocity,
the force symbol, default friction parameters), its failure predicate (as text, for the record:
the predicate the simulator evaluates is generated code, ``NAME_contacts``,
:mod:`sim.artifacts`) and its default initial state. Everything else in ``sim`` asks these
facts; nothing is keyed to a particular plant.

``generated/manifest.json`` holds them under ``plants.<plant spec>`` (written by
:meth:`synth.Plant.facts`). This module reads JSON only: no sympy, no eval.

    facts = plant_facts("generated", "sipc")
    facts.state_names      # ('X', 'theta', 'Xdot', 'thetadot')
    facts.contact_names    # ('cart',)
    facts.contacts[0].velocity_index   # 2
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "ContactFacts",
    "Parameter",
    "PlantFacts",
    "Quantity",
    "folder_plants",
    "plant_facts",
]


class _MalformedError(ValueError):
    pass


def _error(message: str):
    # ArtifactError lives in sim.artifacts, which imports this module: import it late
    from sim.artifacts import ArtifactError

    return ArtifactError(message)


@dataclass(frozen=True)
class Quantity:
    """A named state or input and its unit (None if the plant gives none)."""

    name: str
    unit: str | None = None


@dataclass(frozen=True)
class Parameter:
    """A plant parameter: name, default value, unit."""

    name: str
    default: float
    unit: str | None = None


@dataclass(frozen=True)
class ContactFacts:
    """A friction site: ``velocity`` is the name of the state that is the sliding velocity
    (at index ``velocity_index``), ``force`` the symbol where the friction force enters
    ``f(x, u, p, F)``, ``parameters`` the contact's default friction parameters by name."""

    name: str
    velocity: str
    velocity_index: int
    force: str
    unit: str | None
    parameters: dict


@dataclass(frozen=True)
class PlantFacts:
    """What the manifest says about one plant (:meth:`synth.Plant.facts`).

    Attributes
    ----------
    spec : the plant spec the manifest keys it by (``"sipc"``, ``"path.py:fn"``).
    name : the plant's own name (file stems: ``NAME_dynamics``).
    states, inputs : :class:`Quantity` tuples, in the order of ``x`` and ``u``.
    parameters : :class:`Parameter` tuple, in the order of the generated code's ``p[]``.
    contacts : :class:`ContactFacts` tuple, in the order of ``F``.
    failure : the failure predicate as text (``"Abs(theta) > pi/2"``), or None.
    initial_state : default initial state (n numbers), or None.
    """

    spec: str
    name: str
    states: tuple
    inputs: tuple
    parameters: tuple
    contacts: tuple
    failure: str | None
    initial_state: tuple | None

    @property
    def n(self) -> int:
        """Number of states."""
        return len(self.states)

    @property
    def m(self) -> int:
        """Number of inputs."""
        return len(self.inputs)

    @property
    def k(self) -> int:
        """Number of contacts."""
        return len(self.contacts)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.inputs)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def contact_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.contacts)

    @property
    def parameter_defaults(self) -> dict[str, float]:
        """``{name: default}`` in the order of ``p[]``."""
        return {p.name: p.default for p in self.parameters}

    def state_index(self, name: str) -> int:
        """Index of the state ``name`` in ``x``.

        Raises
        ------
        ValueError
            No such state (the message lists the plant's states).
        """
        if name not in self.state_names:
            raise ValueError(
                f"plant {self.name} has no state {name!r} (states: {', '.join(self.state_names)})"
            )
        return self.state_names.index(name)

    def input_index(self, name: str) -> int:
        """Index of the input ``name`` in ``u`` (ValueError listing the inputs if unknown)."""
        if name not in self.input_names:
            raise ValueError(
                f"plant {self.name} has no input {name!r} (inputs: {', '.join(self.input_names)})"
            )
        return self.input_names.index(name)

    def contact(self, name: str) -> ContactFacts:
        """The contact ``name`` (ValueError listing the plant's contacts if unknown)."""
        for c in self.contacts:
            if c.name == name:
                return c
        known = ", ".join(self.contact_names) or "none"
        raise ValueError(f"plant {self.name} has no contact {name!r} (contacts: {known})")

    @classmethod
    def from_record(cls, spec: str, record: dict, where: str = "manifest") -> PlantFacts:
        """Facts from a manifest's ``plants.<spec>`` record.

        Raises
        ------
        sim.artifacts.ArtifactError
            A malformed record (one line naming what is wrong).
        """
        try:
            return cls._parse(spec, record)
        except _MalformedError as exc:
            raise _error(f"{where}: plant {spec!r}: {exc}") from None
        except (KeyError, TypeError, AttributeError) as exc:
            raise _error(f"{where}: plant {spec!r}: malformed facts ({exc!r})") from None

    @classmethod
    def _parse(cls, spec, record) -> PlantFacts:
        if not isinstance(record, dict):
            raise _MalformedError("facts must be a table")
        states = tuple(Quantity(_name(s["name"]), s.get("unit")) for s in record["states"])
        inputs = tuple(Quantity(_name(s["name"]), s.get("unit")) for s in record["inputs"])
        if not states:
            raise _MalformedError("no states")
        parameters = tuple(
            Parameter(_name(p["name"]), _number(p["default"], p["name"]), p.get("unit"))
            for p in record.get("parameters", [])
        )
        names = [s.name for s in states]
        contacts = []
        for c in record.get("contacts", []):
            velocity = _name(c["velocity"])
            if velocity not in names:
                raise _MalformedError(
                    f"contact {c['name']!r}: velocity {velocity!r} is not a state"
                )
            params = {
                _name(k): _number(v, f"{c['name']}.{k}")
                for k, v in (c.get("parameters") or {}).items()
            }
            contacts.append(
                ContactFacts(
                    _name(c["name"]),
                    velocity,
                    names.index(velocity),
                    _name(c["force"]),
                    c.get("unit"),
                    params,
                )
            )
        x0 = record.get("initial_state")
        if x0 is not None:
            x0 = tuple(_number(v, "initial_state") for v in x0)
            if len(x0) != len(states):
                raise _MalformedError(
                    f"initial_state has {len(x0)} entries for {len(states)} states"
                )
        failure = record.get("failure")
        if failure is not None and not isinstance(failure, str):
            raise _MalformedError("failure must be text")
        return cls(
            spec=str(spec),
            name=_name(record.get("name", spec)),
            states=states,
            inputs=inputs,
            parameters=parameters,
            contacts=tuple(contacts),
            failure=failure,
            initial_state=x0,
        )

    def as_dict(self) -> dict:
        """JSON-ready summary (for ``config.json``)."""
        return {
            "spec": self.spec,
            "name": self.name,
            "states": list(self.state_names),
            "inputs": list(self.input_names),
            "parameters": self.parameter_defaults,
            "contacts": {c.name: {"velocity": c.velocity, "force": c.force} for c in self.contacts},
            "failure": self.failure,
        }


def _name(value) -> str:
    if not isinstance(value, str) or not value:
        raise _MalformedError(f"expected a name, got {value!r}")
    return value


def _number(value, what) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _MalformedError(f"{what}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise _MalformedError(f"{what}: not finite ({value!r})")
    return float(value)


def folder_plants(folder, manifest: dict | None = None) -> dict[str, PlantFacts]:
    """``{plant spec: PlantFacts}`` of every plant in the generated ``folder``'s manifest.

    Raises
    ------
    sim.artifacts.ArtifactError
        No manifest, or malformed facts.
    """
    from pathlib import Path

    from sim.artifacts import read_manifest

    folder = Path(folder)
    manifest = read_manifest(folder) if manifest is None else manifest
    plants = manifest.get("plants", {})
    if not isinstance(plants, dict):
        raise _error(f"{folder / 'manifest.json'}: 'plants' must be a table")
    where = str(folder / "manifest.json")
    return {spec: PlantFacts.from_record(spec, rec, where) for spec, rec in plants.items()}


def plant_facts(folder, plant: str) -> PlantFacts:
    """The facts of the plant ``plant`` (its spec, as the manifest keys it) in ``folder``.

    Raises
    ------
    sim.artifacts.ArtifactError
        No manifest, no such plant (the message lists the folder's plants), malformed facts.
    """
    plants = folder_plants(folder)
    if plant not in plants:
        known = ", ".join(sorted(plants)) or "none"
        raise _error(f"{folder}: no plant {plant!r} in its manifest (plants: {known})")
    return plants[plant]
