"""The one acceptance rule of a term, for every physics (docs/diagnose.md section 7).

A term fitted for a mismatch component is accepted when, both:

1. **it explains the component's structure**: the detector that located the component (the structure
   stage for a line or resonance the model lacked, the torque comparison for a resonance that moved
   with torque) no longer finds it with the term in the model;
2. **it explains the component's cells, by more than its parameters can**: over the component's own
   cells (its columns +-2 bins, every channel and recording; a resonance's window) the squared dB errors
   fall by more than the Bayesian information criterion charges for the term's fitted parameters,
   ``n ln(S_before / S_after) > k ln(n)`` (n cells, S the mean squared error, k parameters).

The whole misfit is reported, not required to fall: it is a level measure, and a term that puts a
missing line into a model whose transfer paths are 10 dB off at one sensor raises it there (virtual
test B's polygon: cells explained, misfit 113.2 -> 114.4 before the level refit). No physics has an
exemption. The false-alarm rate of the rule is that of the structure stage (a
component must be located first, at family-wise ``alpha``) times the chance that a term explains a
chance feature: measured on the control runs (docs/diagnose.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .mismatch import MismatchComponent
from .overlay import Comparison

__all__ = ["Verdict", "delta_bic", "judge", "local_errors", "local_misfit", "n_parameters"]

@dataclass(frozen=True, slots=True)
class Verdict:
    """Whether a fitted term is accepted, and the numbers of the three conditions."""

    accepted: bool
    reason: str  # what failed ("" when accepted)
    structure_explained: bool
    delta_bic: float  # n ln(S_before / S_after) - k ln(n) over the component's cells
    n_cells: int
    n_parameters: int
    misfit_before: float
    misfit_after: float


def _local_cells(comp: MismatchComponent, comparisons: Sequence[Comparison]) -> tuple[np.ndarray, np.ndarray]:
    """(squared dB error, its expectation if the model were right) of every cell of the component."""
    e2s, exs = [], []
    for cmp in comparisons:
        for c in cmp.channels:
            if comp.width_hz > 0:
                # a resonance: the broadband over its window against the model's broadband (its cells lie below
                # the floor-referenced signal cells of the misfit)
                i = int(np.argmin(np.abs(c.frequency_hz - comp.frequency_hz)))
                w = max(2, round(0.5 * comp.width_hz / float(c.frequency_hz[1] - c.frequency_hz[0])))
                sl = slice(max(0, i - w), i + w + 1)
                with np.errstate(divide="ignore", invalid="ignore"):
                    e = 10 * np.log10(c.measured_f[:, sl]) - 10 * np.log10(c.model_f[:, sl])
                ex = np.broadcast_to(2.0 * c.sigma_db[:, None] ** 2, e.shape)
            else:
                if comp.kind == "order":
                    axis, pm, ps, ref, s1 = c.orders, c.measured_o, c.model_o, c.floor_o, c.sigma_db_o
                    i = int(np.argmin(np.abs(axis - comp.order)))
                else:
                    axis, pm, ps, ref, s1 = c.frequency_hz, c.measured_f, c.model_f, c.floor_f, c.sigma_db
                    i = int(np.argmin(np.abs(axis - comp.frequency_hz)))
                sl = slice(max(0, i - 2), i + 3)
                with np.errstate(divide="ignore", invalid="ignore"):
                    e = 10 * np.log10(pm[:, sl]) - 10 * np.log10(np.fmax(ps[:, sl], ref[:, sl]))
                ex = np.broadcast_to((s1[:, None] ** 2) * np.where(ps[:, sl] > ref[:, sl], 2.0, 1.0), e.shape)
            ok = np.isfinite(e)
            e2s.append(e[ok] ** 2)
            exs.append(ex[ok])
    if not e2s:
        return np.empty(0), np.empty(0)
    return np.concatenate(e2s), np.concatenate(exs)


def local_misfit(comp: MismatchComponent, comparisons: Sequence[Comparison]) -> float:
    """Misfit (dB^2, as in docs/diagnose.md) over the component's columns (+-2 bins) of every channel and recording."""
    e2, ex = _local_cells(comp, comparisons)
    return max(0.0, float(np.mean(e2 - ex))) if e2.size else 0.0


def local_errors(comp: MismatchComponent, comparisons: Sequence[Comparison]) -> tuple[float, int]:
    """(mean squared dB error, number of cells) over the component's cells."""
    e2, _ = _local_cells(comp, comparisons)
    return (float(np.mean(e2)), int(e2.size)) if e2.size else (0.0, 0)


def n_parameters(physics: str, parameters: Mapping[str, object]) -> int:
    """How many numbers the term's fit chose (the k of the information criterion)."""
    if physics == "wheel_polygonization":
        return max(1, len(parameters.get("orders", ()) or ()))  # an amplitude per order
    if physics == "mesh_harmonics":
        return max(1, len(parameters.get("harmonics", ()) or ()))
    if physics == "structural_mode":  # frequency, damping and a participation per channel
        return 2 + max(1, len(parameters.get("participation", {}) or {}))
    if physics == "motor_torque_ripple":  # its fraction and the slip
        return 2
    if physics in ("torque_dependent_stiffness", "wheelset_flexibility"):
        return 2  # the mode's reference frequency and mesh share; the bending modes' damping and box amplitude
    return 1  # eccentricity am, contact-loss depth, a switch's level


def delta_bic(comp: MismatchComponent, before: Sequence[Comparison], after: Sequence[Comparison], k: int) -> float:
    """``n ln(S_before / S_after) - k ln(n)`` over the component's cells (> 0: the term explains them)."""
    s0, n = local_errors(comp, before)
    s1, _ = local_errors(comp, after)
    return n * math.log(s0 / s1) - k * math.log(n) if n and s0 > 0 and s1 > 0 else -math.inf


def judge(comp: MismatchComponent, physics: str, parameters: Mapping[str, object],
          before: Sequence[Comparison], after: Sequence[Comparison], misfit_before: float, misfit_after: float,
          still_located: Callable[[], bool]) -> Verdict:
    """The acceptance rule (module docstring) for a term fitted for `comp`.

    `still_located()` runs the detector that located `comp` on the model with the term and says whether
    it still finds the component there.
    """
    k = n_parameters(physics, parameters)
    dbic = delta_bic(comp, before, after, k)
    n = local_errors(comp, before)[1]
    if not math.isfinite(misfit_after):
        return Verdict(False, "the fit was rejected", False, dbic, n, k, misfit_before, misfit_after)
    if not dbic > 0:
        return Verdict(False, f"its cells improve less than its {k} parameters can (delta BIC {dbic:.1f})", False, dbic,
                       n, k, misfit_before, misfit_after)
    if still_located():
        return Verdict(False, "the model with it still lacks the feature", False, dbic, n, k, misfit_before,
                       misfit_after)
    return Verdict(True, "", True, dbic, n, k, misfit_before, misfit_after)
