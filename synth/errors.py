"""Errors raised by synthesis; the CLI maps each to one ``synth: error: ...`` line, exit 2."""

__all__ = ["SynthesisError", "StabilizabilityError", "ValidityWarning", "WeightError"]


class SynthesisError(ValueError):
    """Inputs for which no controller can be synthesised."""


class StabilizabilityError(SynthesisError):
    """The linearisation is not stabilisable (or not detectable through Q): no LQR term."""


class WeightError(SynthesisError):
    """Q is not symmetric positive semidefinite or R is not symmetric positive definite."""


class ValidityWarning(UserWarning):
    """A synthesised series is trusted over less than :data:`synth.validity.WARN_FRACTION` of
    the plant's typical magnitude of a state (:attr:`synth.controller.Controller.validity`)."""
