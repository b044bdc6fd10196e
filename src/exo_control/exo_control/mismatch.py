"""Model mismatch of the controller (issue #12 items 1 and 3): the law's model from wrong parameters.

ROS-free, shared by the offline runner (``exo_sim.mismatch`` re-exports it) and the controller node
(:meth:`ModelMismatch.one_dynamics`: the model of the offline trial ``noise_trial``).

:class:`ModelMismatch` turns the model a law would use (the plant's, or a condition's explicit
``controller_model``) into the one it does use. The plant is never changed. In this order:

1. ``mass_error``: every segment mass (human and exoskeleton component) multiplied by
   ``1 + mass_error``; the informative body mass is scaled alike (so the subject's plausibility
   checks still hold); lengths and gravity are kept.
2. ``exoskeleton_known`` False: the exoskeleton component masses dropped ("exoskeleton masses
   unknown to the controller").
3. Per-segment scale factors of the leg segments, in the order (thigh, shank, foot), **the same on
   both sides**: ``mass_scale`` multiplies the segment's model mass (human + exoskeleton, after 1.
   and 2.), ``length_scale`` its length, ``inertia_scale`` its centroidal moment of inertia.
   The subject model (:mod:`exo_dynamics.subject`) makes every segment a uniform rod: centre of
   mass at mid-length (a ratio, 1/2), centroidal inertia m l^2 / 12. So a length factor scales,
   consistently, the joint-to-joint length, the centre-of-mass distance (the ratio 1/2 is kept)
   and, through l^2, the inertia; the inertia factor multiplies the centroidal inertia on top of
   that (I = f_I m l^2 / 12, no longer a uniform rod's). In the leg constants of
   :mod:`exo_dynamics._closed_form`: E_j and D_jk (j < k) from the scaled masses and lengths,
   D_jj = L_j^2 (m_j / 3 + sum_{i>j} m_i) + (f_I,j - 1) m_j L_j^2 / 12. The trunk is not scaled (it
   does not enter the leg dynamics with the pelvis held or prescribed).
4. ``random_percent`` = x > 0: every trial draws its own factors, each of the nine (quantity,
   segment) factors multiplied by 1 + u, u uniform in [-x/100, x/100], from
   ``numpy.random.default_rng([seed, condition index, trial, 1])`` (:meth:`ModelMismatch.factors`:
   ``uniform(-1, 1, (3, 3))``, rows mass, length, inertia; columns thigh, shank, foot; both sides
   alike). A trial's draw depends only on (seed, condition, trial): not on the batch, the chunking
   or the engine; the trailing 1 keeps it independent of the sensor noise drawn with the same seed
   (``default_rng([noise_seed, condition, trial])``). Every trial then has its own controller
   model (per-row parameters, :class:`exo_dynamics.legs.LegDynamics`), in both engines.

``ModelMismatch()`` (no error) rebuilds the same parameters, so its results are the exact-model
results bit for bit; factors of exactly 1 give the exact parameters bit for bit (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from exo_dynamics import ExoModel
from exo_dynamics import _closed_form as cf
from exo_dynamics.errors import ParameterError, ShapeError
from exo_dynamics.legs import LegDynamics

#: The scaled segments, per side (model segments 1-3 left, 4-6 right).
SCALED_SEGMENTS: tuple[str, ...] = ("thigh", "shank", "foot")
#: The scaled quantities, the rows of :meth:`ModelMismatch.factors`.
SCALED_QUANTITIES: tuple[str, ...] = ("mass", "length", "inertia")
#: The last entry of a trial's generator seed (keeps the draw apart from the sensor noise's).
MISMATCH_STREAM = 1


def _factors(value, name: str) -> tuple[float, float, float]:
    try:
        f = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        f = ()
    if (len(f) != 3 or isinstance(value, str) or any(isinstance(x, bool) for x in value)
            or not all(math.isfinite(x) and x > 0 for x in f)):
        raise ParameterError(f"{name}: expected 3 finite scale factors > 0 ({', '.join(SCALED_SEGMENTS)}; "
                             f"a factor <= 0 makes a segment's {name.split('_')[0]} <= 0), got {value!r}")
    return f


@dataclass(frozen=True)
class ModelMismatch:
    """How the controller's model differs from the one it is given (module docstring).

    Attributes
    ----------
    mass_error : float
        Relative error of every segment mass in the controller's model, dimensionless, > -1
        (0.2: the controller believes the segments 20 % heavier).
    exoskeleton_known : bool
        False: the controller's model has no exoskeleton component masses.
    mass_scale, length_scale, inertia_scale : tuple of 3 float
        Scale factors > 0 of the leg segments' mass, length and centroidal inertia, order
        (thigh, shank, foot), both sides alike; dimensionless, 1 = exact.
    random_percent : float
        x in [0, 100): each of the nine factors also multiplied by 1 + U(-x/100, x/100), drawn per
        trial; 0 = none.
    seed : int
        Seed of the random factors, >= 0 (combined with (condition index, trial)).
    """

    mass_error: float = 0.0
    exoskeleton_known: bool = True
    mass_scale: tuple[float, ...] = (1.0, 1.0, 1.0)
    length_scale: tuple[float, ...] = (1.0, 1.0, 1.0)
    inertia_scale: tuple[float, ...] = (1.0, 1.0, 1.0)
    random_percent: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        e = self.mass_error
        if isinstance(e, bool) or not isinstance(e, (int, float)) or not math.isfinite(e) or e <= -1:
            raise ParameterError(f"mass_error: expected a finite relative error > -1, got {e!r}")
        object.__setattr__(self, "mass_error", float(e))
        if not isinstance(self.exoskeleton_known, bool):
            raise ParameterError(f"exoskeleton_known: expected True or False, got {self.exoskeleton_known!r}")
        for name in ("mass_scale", "length_scale", "inertia_scale"):
            object.__setattr__(self, name, _factors(getattr(self, name), name))
        x = self.random_percent
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or not 0 <= x < 100:
            raise ParameterError(f"random_percent: expected a percentage >= 0 and < 100 (at 100 a factor "
                                 f"can reach 0), got {x!r}")
        object.__setattr__(self, "random_percent", float(x))
        s = self.seed
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ParameterError(f"seed: expected an integer >= 0, got {s!r}")
        object.__setattr__(self, "seed", int(s))

    @property
    def scaled(self) -> bool:
        """True with a per-segment factor other than 1 or random factors."""
        return self.random_percent > 0 or any(
            f != 1.0 for f in (*self.mass_scale, *self.length_scale, *self.inertia_scale))

    @property
    def is_exact(self) -> bool:
        return self.mass_error == 0.0 and self.exoskeleton_known and not self.scaled

    @property
    def label(self) -> str:
        """``exact`` or e.g. ``masses +20%, exoskeleton unknown, thigh/shank/foot length x1.1/1/1``."""
        if self.is_exact:
            return "exact"
        parts = [f"masses {100 * self.mass_error:+g}%"] if self.mass_error else []
        if not self.exoskeleton_known:
            parts.append("exoskeleton unknown")
        for q in SCALED_QUANTITIES:
            f = getattr(self, f"{q}_scale")
            if any(x != 1.0 for x in f):
                parts.append(f"{'/'.join(SCALED_SEGMENTS)} {q} x{'/'.join(f'{x:g}' for x in f)}")
        if self.random_percent:
            parts.append(f"random +/-{self.random_percent:g}% per factor and trial (seed {self.seed})")
        return ", ".join(parts)

    def controller_model(self, model: ExoModel) -> ExoModel:
        """The controller's model built from ``model``'s subject with ``mass_error`` and
        ``exoskeleton_known`` (always rebuilt). A model of one subject cannot carry the
        per-segment or random factors: use :meth:`controller_dynamics` for those."""
        if self.scaled:
            raise ParameterError(f"model_mismatch: expected no per-segment or random factors for one "
                                 f"ExoModel (use controller_dynamics), got {self.label}")
        subj = model.subject
        f = 1.0 + self.mass_error
        human = {s: replace(seg, mass_kg=seg.mass_kg * f) for s, seg in subj.human.items()}
        exo = {s: m * f for s, m in subj.exoskeleton_kg.items()}
        body = None if subj.body_mass_kg is None else subj.body_mass_kg * f
        subj = replace(subj, human=human, exoskeleton_kg=exo, body_mass_kg=body)
        if not self.exoskeleton_known:
            subj = subj.without_exoskeleton()
        return ExoModel(subj, model.gravity_acceleration)

    def factors(self, row_seed=(0, 0)) -> np.ndarray:
        """The factors of one trial: (3, 3), rows mass, length, inertia; columns thigh, shank,
        foot; dimensionless (the deterministic scales times the trial's random draw)."""
        f = np.array([self.mass_scale, self.length_scale, self.inertia_scale])
        if self.random_percent:
            parts = [self.seed, *(int(x) for x in np.atleast_1d(row_seed)), MISMATCH_STREAM]
            u = np.random.default_rng(parts).uniform(-1.0, 1.0, (3, 3))
            f = f * (1.0 + (self.random_percent / 100.0) * u)
        return f

    def controller_dynamics(self, models: Sequence[ExoModel], counts: Sequence[int],
                            row_seeds=None) -> LegDynamics:
        """The controller's legs for ``models[k]`` on ``counts[k]`` consecutive rows.

        Parameters
        ----------
        models : sequence of ExoModel
            The models the law would use (one per condition).
        counts : sequence of int
            Rows (trials) per model.
        row_seeds : array_like of int, (N, S), optional
            Each row's seed for the random factors (the runner's (condition index, trial));
            default (k, i) for trial i of model k.

        Returns
        -------
        LegDynamics
            Per-row parameters (N = sum(counts) rows). Without per-segment or random factors the
            stack of :meth:`controller_model` (the exact model bit for bit when ``is_exact``).
        """
        if len(models) != len(counts):
            raise ShapeError(f"counts: expected one count per model ({len(models)}), got {len(counts)}")
        if not self.scaled:
            return LegDynamics.stack([self.controller_model(m) for m in models], counts)
        base = replace(self, mass_scale=(1.0,) * 3, length_scale=(1.0,) * 3, inertia_scale=(1.0,) * 3,
                       random_percent=0.0)
        n = int(sum(counts))
        seeds = (np.array([(k, i) for k, c in enumerate(counts) for i in range(c)]) if row_seeds is None
                 else np.asarray(row_seeds))
        if seeds.shape[0] != n or seeds.ndim not in (1, 2):
            raise ShapeError(f"row_seeds: expected shape ({n},) or ({n}, S), got {seeds.shape}")
        model_of_row = np.repeat(np.arange(len(models)), counts)
        built = [base.controller_model(m) for m in models]
        masses = np.array([m.masses for m in built])[model_of_row]      # (N, 7), kg
        lengths = np.array([m.lengths for m in built])[model_of_row]    # (N, 7), m
        g = np.array([m.gravity_acceleration for m in built], dtype=float)[model_of_row]
        f = np.stack([self.factors(s) for s in seeds])                   # (N, 3, 3)
        return LegDynamics(scaled_params(masses, lengths, g, f[:, 0], f[:, 1], f[:, 2]), n)

    def one_dynamics(self, model: ExoModel, row_seed=(0, 0)) -> LegDynamics:
        """The controller's legs for one state at a time (the controller node): scalar parameters,
        ``model.leg_dynamics()`` itself when exact, else the row ``row_seed`` (condition index,
        trial) of :meth:`controller_dynamics` (the offline runner's trial's model)."""
        if self.is_exact:
            return model.leg_dynamics()
        one = self.controller_dynamics([model], [1], np.array([row_seed]))
        return LegDynamics(one._scalar_params())

    @classmethod
    def from_dict(cls, data) -> "ModelMismatch":
        """The inverse of :meth:`to_dict` (missing keys: the defaults; a bag's settings)."""
        def get(key, default):
            v = data.get(key)
            return default if v is None else v

        scales = [tuple(get(f"controller_{q}_scale_{s}", 1.0) for s in SCALED_SEGMENTS) for q in SCALED_QUANTITIES]
        return cls(get("controller_mass_error", 0.0), get("controller_exoskeleton_known", True), *scales,
                   get("controller_random_mismatch_percent", 0.0), get("controller_mismatch_seed", 0))

    def to_dict(self) -> dict:
        out = {"controller_mass_error": self.mass_error,
               "controller_exoskeleton_known": self.exoskeleton_known}
        for q in SCALED_QUANTITIES:
            out.update({f"controller_{q}_scale_{s}": v for s, v in zip(SCALED_SEGMENTS, getattr(self, f"{q}_scale"))})
        out["controller_random_mismatch_percent"] = self.random_percent
        out["controller_mismatch_seed"] = self.seed
        return out


def scaled_params(masses, lengths, g, mass_scale, length_scale, inertia_scale) -> cf.Params:
    """Model parameters with the leg segments scaled (module docstring, item 3), per row.

    Parameters
    ----------
    masses, lengths : ndarray, (N, 7)
        Segment masses (kg) and lengths (m) in model segment order (trunk, left thigh, shank,
        foot, right thigh, shank, foot).
    g : ndarray, (N,)
        Gravity, m/s^2.
    mass_scale, length_scale, inertia_scale : ndarray, (N, 3)
        Factors of (thigh, shank, foot), both sides alike; dimensionless, > 0.

    Returns
    -------
    Params
        Fields of shape (N,). Factors of exactly 1 give, bit for bit, the parameters
        :func:`exo_dynamics._closed_form.make_params` builds from ``masses`` and ``lengths``.
    """
    masses, lengths = np.asarray(masses, dtype=float), np.asarray(lengths, dtype=float)
    ms, ls, inert = (np.tile(np.asarray(x, dtype=float), (1, 2)) for x in (mass_scale, length_scale, inertia_scale))
    m = masses.copy()
    ln = lengths.copy()
    m[:, 1:] = masses[:, 1:] * ms
    ln[:, 1:] = lengths[:, 1:] * ls
    P = cf.make_params(list(m.T), list(ln.T), np.asarray(g, dtype=float))

    def with_inertia(K: cf.LegConstants, side: int) -> cf.LegConstants:
        extra = [(inert[:, 3 * side + j] - 1.0) * m[:, 1 + 3 * side + j] * ln[:, 1 + 3 * side + j] ** 2 / 12
                 for j in range(3)]
        return K._replace(D11=K.D11 + extra[0], D22=K.D22 + extra[1], D33=K.D33 + extra[2])

    return P._replace(left=with_inertia(P.left, 0), right=with_inertia(P.right, 1))
