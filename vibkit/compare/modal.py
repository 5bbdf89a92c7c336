"""Modes identified from the measurement (operational modal analysis) as evidence for the diagnosis.

The structure stage (:mod:`vibkit.compare.structure`) sees a resonance as a hump of the measured
level; operational modal analysis (:mod:`vibkit.dsp.oma`, SSI-cov with the order lines removed
first) sees it as a pole with a damping and a shape over the response channels, whatever its level.
Both are structure, not level, so a transfer path 5-20 dB off moves neither. The diagnosis uses the
identified modes in three ways (docs/diagnose.md section 3c):

1. **A mode the config lacks** — an identified pole shown to stay at its frequency over a speed span
   where an order line would have moved (``speed_exponent`` measured, :func:`vibkit.dsp.oma.operational_modes`
   step 5; a pole seen at one speed only may be a line the harmonic test could not rule out, and on a
   cruise no pole can be told from a line this way), with no mode of the config within its frequency
   tolerance — is a mismatch component like any located by the
   structure stage: it goes through naming (``structural_mode``, or the retune of a known mode it
   lies next to) and is accepted only by the one acceptance rule (its cells improve by more than its
   parameters can; condition 1 is that the model then holds a mode at the pole).
2. **Evidence on every frequency candidate**: whether a pole was identified there, its damping and
   why it is not an order line; or, where the identification covers the frequency and finds none,
   that it did not.
3. **Across runs at different torques** the modes are tracked (:func:`vibkit.dsp.oma.track_modes`)
   and their shifts reported: seed 003's torque-dependent stiffness moves the housing modes. The
   shift is added to the evidence of the resonance peaks' torque candidate; where the peaks give
   none, a tracked mode next to a known one that moves by two frequency cells or more is the
   ``torque_dependent_stiffness`` candidate itself (:func:`torque_candidates`).

The identification needs two response channels or more; a recording without them, or on which it
fails, simply gives no modal evidence (said in ``DiagnosisResult.params["modal"]``).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

from ..config import ModelConfig
from ..dsp.oma import IdentifiedMode, TrackedMode, operational_modes, track_modes
from ..errors import ParameterError
from .mismatch import MismatchComponent, located_near
from .naming import NEAR_MODE_REL, Candidate
from .overlay import Comparison

__all__ = ["ModalEvidence", "evidence_text", "identify", "modal_components", "pole_near", "torque_candidates"]

log = logging.getLogger(__name__)

FREQ_TOL_REL = 0.02  # a pole and a mode of the config are the same mode within 2 % (track_modes' pairing, oma.py)


@dataclass(frozen=True, slots=True, eq=False)
class ModalEvidence:
    """The modes identified on each recording's measurement (None where the identification could not run)."""

    runs: tuple[tuple[IdentifiedMode, ...] | None, ...]
    bands_hz: tuple[tuple[float, float] | None, ...]
    notes: tuple[str, ...]  # why a run has no identification
    tracked: tuple[TrackedMode, ...] = ()  # across runs at different torques
    torques_nm: tuple[float | None, ...] = ()
    tracked_torques_nm: tuple[float, ...] = ()  # the mean torque of each run of `tracked`, in its order

    def to_json(self) -> dict[str, object]:
        return {"runs": [None if r is None else [m.to_json() for m in r] for r in self.runs],
                "bands_hz": [None if b is None else list(b) for b in self.bands_hz], "notes": list(self.notes),
                "tracked": [t.to_json() for t in self.tracked], "torques_nm": list(self.torques_nm)}


def identify(comparisons: Sequence[Comparison], config: ModelConfig) -> ModalEvidence:
    """Operational modes of every recording's measured response channels (order lines removed first)."""
    from ..dsp.oma import candidate_orders

    runs: list[tuple[IdentifiedMode, ...] | None] = []
    bands: list[tuple[float, float] | None] = []
    notes: list[str] = []
    for cmp in comparisons:
        chans = [cmp.recording[c.channel] for c in cmp.channels if c.channel in cmp.recording]
        try:
            res = operational_modes(chans, cmp.speed, orders=candidate_orders(config))
        except Exception as exc:  # optional evidence: an identification that cannot run must not stop the diagnosis
            if not isinstance(exc, ParameterError):  # (a ParameterError is a run it does not apply to, e.g. one channel)
                log.warning("%s: operational modal analysis failed (%s: %s); no modal evidence from it", cmp.source,
                            type(exc).__name__, exc)
            runs.append(None)
            bands.append(None)
            notes.append(f"{cmp.source}: no operational modal analysis ({exc})")
            continue
        runs.append(tuple(m for m in res.modes if not m.moves_with_speed))
        bands.append(tuple(res.band_hz))  # type: ignore[arg-type]
    tracked: tuple[TrackedMode, ...] = ()
    torques = tuple(c.mean_torque_nm for c in comparisons)
    ok = [i for i, r in enumerate(runs) if r]
    if len(ok) >= 2 and len({round(torques[i] or 0.0, -1) for i in ok if torques[i] is not None}) >= 2:
        order = sorted((i for i in ok if torques[i] is not None), key=lambda i: torques[i])  # type: ignore[arg-type, return-value]
        tracked = tuple(track_modes([runs[i] for i in order],  # type: ignore[misc]
                                    labels=[f"{torques[i]:.0f}_nm" for i in order]))
        return ModalEvidence(tuple(runs), tuple(bands), tuple(notes), tracked, torques,
                             tuple(float(torques[i]) for i in order))  # type: ignore[arg-type]
    return ModalEvidence(tuple(runs), tuple(bands), tuple(notes), (), torques)


def pole_near(evidence: ModalEvidence, freq_hz: float, tol_rel: float = FREQ_TOL_REL) -> IdentifiedMode | None:
    """The identified mode nearest `freq_hz` within `tol_rel`, over every run."""
    best = None
    for run in evidence.runs:
        for m in run or ():
            if abs(m.freq_hz - freq_hz) <= tol_rel * freq_hz and (best is None or
                                                                 abs(m.freq_hz - freq_hz) < abs(best.freq_hz - freq_hz)):
                best = m
    return best


def covered(evidence: ModalEvidence, freq_hz: float) -> bool:
    """Did some run's identification cover `freq_hz` (its band holds it)?"""
    return any(b is not None and b[0] <= freq_hz <= b[1] for b in evidence.bands_hz)


def evidence_text(evidence: ModalEvidence, freq_hz: float) -> str:
    """What the operational modal analysis says at `freq_hz` (empty when it did not cover it)."""
    m = pole_near(evidence, freq_hz)
    if m is not None:
        return (f"operational modal analysis identifies a pole at {m.freq_hz:.1f} Hz, damping {m.damping_ratio:.3f} "
                f"({m.why})")
    if covered(evidence, freq_hz):
        return f"operational modal analysis identifies no pole within {FREQ_TOL_REL:.0%} of {freq_hz:.1f} Hz"
    return ""


def modal_components(evidence: ModalEvidence, config: ModelConfig, comparisons: Sequence[Comparison],
                     located: Sequence[MismatchComponent] = ()) -> list[MismatchComponent]:
    """A mismatch component for every identified pole that stays put over the speed (module docstring) with no
    mode of `config` within its tolerance and no located resonance component already at it; strongest evidence
    (most runs, then most stable poles) first."""
    c0 = comparisons[0].channels[0]
    df = float(c0.frequency_hz[1] - c0.frequency_hz[0])
    out: list[tuple[tuple[int, int], MismatchComponent]] = []
    seen: list[float] = []
    for run in evidence.runs:
        for m in run or ():
            if m.speed_exponent is None:  # not shown to stay put while the speed changed: not evidence of a mode
                continue
            f = m.freq_hz
            tol = max(FREQ_TOL_REL * f, 2 * df)
            if any(abs(k.freq_hz - f) <= tol for k in config.modes) or any(abs(s - f) <= tol for s in seen):
                continue
            if located_near(located, f, tol):
                continue
            if f > float(c0.frequency_hz[-1]):
                continue
            seen.append(f)
            n_runs = sum(1 for r in evidence.runs if r and any(abs(x.freq_hz - f) <= tol for x in r))
            n_bins = sum(int(c.channels[0].speed_kmh.size) for c in comparisons)
            v_lo = min(float(c.speed.speed_kmh.min()) for c in comparisons)
            v_hi = max(float(c.speed.speed_kmh.max()) for c in comparisons)
            comp = MismatchComponent(
                kind="frequency", sign="excess", order=math.nan, frequency_hz=float(f), z=math.nan, z_other=math.nan,
                excess_db=0.0, peak_db=0.0, speed_kmh=(v_lo, v_hi), n_bins=n_bins, n_observed=n_bins,
                model_above_floor_db=math.nan, channels=tuple(c.channel for c in comparisons[0].channels),
                source="operational modal analysis",
                # its cells: the half-power band of the pole, at least two cells each side
                width_hz=float(max(2.0 * m.damping_ratio * f, 4 * df)))
            out.append(((-n_runs, -m.n_stable), comp))
    return [c for _, c in sorted(out, key=lambda t: t[0])]


def torque_candidates(evidence: ModalEvidence, config: ModelConfig,
                      comparisons: Sequence[Comparison]) -> list[Candidate]:
    """``torque_dependent_stiffness`` from a mode the identification tracks across runs at different torques.

    The tracked mode next to a known mode (within 6 %) whose frequency moves by two frequency cells or
    more from the lowest to the highest torque, while the model's modes are fixed (no
    ``torque_dependent_stiffness`` in the config): the largest such shift. The component is the band
    that holds the mode in every run (both frequencies and two cells beyond), as for the resonance
    peaks' torque comparison (:func:`vibkit.compare.naming.torque_candidates`).
    """
    if config.structure.torque_dependent_stiffness or not evidence.tracked or len(evidence.tracked_torques_nm) < 2:
        return []
    c0 = comparisons[0].channels[0]
    df = float(c0.frequency_hz[1] - c0.frequency_hz[0])
    best = None
    for t in evidence.tracked:
        pts = [(tq, f) for tq, f in zip(evidence.tracked_torques_nm, t.freq_hz, strict=True) if f is not None]
        if len(pts) < 2:
            continue
        (t_lo, f_lo), (t_hi, f_hi) = pts[0], pts[-1]
        near = [m for m in config.modes if abs(m.freq_hz - f_lo) <= NEAR_MODE_REL * m.freq_hz]
        if not near or t_hi - t_lo <= 0 or abs(f_hi - f_lo) < 2 * df:
            continue
        if best is None or abs(f_hi - f_lo) > abs(best[2][-1][1] - best[2][0][1]):
            best = (min(near, key=lambda m: abs(m.freq_hz - f_lo)), t, pts)
    if best is None:
        return []
    m, t, pts = best
    (t_lo, f_lo), (t_hi, f_hi) = pts[0], pts[-1]
    lo = min(comparisons, key=lambda c: abs((c.mean_torque_nm or 0.0) - t_lo))
    hi = min(comparisons, key=lambda c: abs((c.mean_torque_nm or 0.0) - t_hi))
    comp = MismatchComponent(
        kind="frequency", sign="excess", order=math.nan, frequency_hz=float(0.5 * (f_lo + f_hi)), z=math.nan,
        z_other=math.nan, excess_db=0.0, peak_db=0.0,
        speed_kmh=(float(lo.speed.speed_kmh.min()), float(hi.speed.speed_kmh.max())), n_bins=0, n_observed=0,
        model_above_floor_db=math.nan, channels=tuple(c.channel for c in lo.channels),
        source="operational modal analysis across torques", width_hz=float(abs(f_hi - f_lo) + 4 * df))
    ev = (f"operational modal analysis tracks the mode next to the known {m.name!r} ({m.freq_hz:.0f} Hz) from "
          f"{f_lo:.1f} Hz at {t_lo:.0f} N*m to {f_hi:.1f} Hz at {t_hi:.0f} N*m ({t.shift_pct:+.1f} %, MAC "
          + ", ".join(f"{x:.2f}" for x in t.mac if x is not None)
          + "), while the model's modes are fixed; a fixed mode cannot move, a mesh/bearing stiffness that grows "
          "with load can: torque_dependent_stiffness")
    return [Candidate("torque_dependent_stiffness",
                      {"mode": m.name, "peaks_hz": {f"{tq:.0f}_nm": f for tq, f in pts},
                       "runs": [(float(tq), float(f)) for tq, f in pts]}, ev, comp, 0)]


def is_modal(comp: MismatchComponent) -> bool:
    return comp.source == "operational modal analysis"
