"""Model mismatch of the controller (issue #12 item 3): the law's model from wrong parameters.

:class:`ModelMismatch` turns the model a law would use (the plant's, or a condition's explicit
``controller_model``) into the one it does use: every segment mass (human and exoskeleton
component) multiplied by ``1 + mass_error``, and the exoskeleton component masses dropped when
``exoskeleton_known`` is False ("exoskeleton masses unknown to the controller"). The
informative body mass is scaled alike (so the subject's plausibility checks still hold); lengths
and gravity are kept. The plant is never changed. ``ModelMismatch()`` (no error) rebuilds the same
parameters, so its results are the exact-model results bit for bit (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from exo_dynamics import ExoModel
from exo_dynamics.errors import ParameterError


@dataclass(frozen=True)
class ModelMismatch:
    """How the controller's model differs from the one it is given.

    Attributes
    ----------
    mass_error : float
        Relative error of every segment mass in the controller's model, dimensionless, > -1
        (0.2: the controller believes the segments 20 % heavier).
    exoskeleton_known : bool
        False: the controller's model has no exoskeleton component masses.
    """

    mass_error: float = 0.0
    exoskeleton_known: bool = True

    def __post_init__(self) -> None:
        e = self.mass_error
        if isinstance(e, bool) or not isinstance(e, (int, float)) or not math.isfinite(e) or e <= -1:
            raise ParameterError(f"mass_error: expected a finite relative error > -1, got {e!r}")
        object.__setattr__(self, "mass_error", float(e))
        if not isinstance(self.exoskeleton_known, bool):
            raise ParameterError(f"exoskeleton_known: expected True or False, got {self.exoskeleton_known!r}")

    @property
    def is_exact(self) -> bool:
        return self.mass_error == 0.0 and self.exoskeleton_known

    @property
    def label(self) -> str:
        """``exact`` or e.g. ``masses +20%, exoskeleton unknown``."""
        if self.is_exact:
            return "exact"
        parts = [f"masses {100 * self.mass_error:+g}%"] if self.mass_error else []
        if not self.exoskeleton_known:
            parts.append("exoskeleton unknown")
        return ", ".join(parts)

    def controller_model(self, model: ExoModel) -> ExoModel:
        """The controller's model built from ``model``'s subject with this mismatch (always rebuilt)."""
        subj = model.subject
        f = 1.0 + self.mass_error
        human = {s: replace(seg, mass_kg=seg.mass_kg * f) for s, seg in subj.human.items()}
        exo = {s: m * f for s, m in subj.exoskeleton_kg.items()}
        body = None if subj.body_mass_kg is None else subj.body_mass_kg * f
        subj = replace(subj, human=human, exoskeleton_kg=exo, body_mass_kg=body)
        if not self.exoskeleton_known:
            subj = subj.without_exoskeleton()
        return ExoModel(subj, model.gravity_acceleration)

    def to_dict(self) -> dict:
        return {"controller_mass_error": self.mass_error,
                "controller_exoskeleton_known": self.exoskeleton_known}
