"""The greedy diagnosis: compare, locate, name, add the term, refit, look again.

Loop (docs/diagnose.md): compare every recording with the model driven by its own speed; locate the
mismatch components; for the strongest component that has candidates, fit each candidate physics
and keep the one that lowers the misfit most (the others are named in the evidence as ruled out);
a term is accepted only when it explains its component (the misfit over the component's own cells
falls by at least a quarter) and the whole misfit falls by 2 % (by any amount when the term takes
3/4 of the component's own misfit away, or for torque_dependent_stiffness). Stop when no
significant component with a candidate remains, after `max_terms` terms, or when the simulation
budget is spent. Last, the levels of every term (line amplitudes, mode participation per channel)
are refitted (vibkit.compare.calibrate).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config import ModelConfig, dumps_config
from ..dsp.speed import SpeedReference
from ..errors import ParameterError
from ..recording import Recording
from .calibrate import Calibration, calibrate
from .fit import FitResult, fit_candidate
from .mismatch import MismatchComponent, locate
from .naming import Candidate, candidates_for, order_scale, torque_candidates
from .overlay import Comparison, Simulator, compare, recompare, response_channels
from .structure import Feature, locate_structure
from .transfer import with_reference

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

__all__ = ["DiagnosisResult", "Finding", "check_recordings", "diagnose", "local_misfit"]

log = logging.getLogger(__name__)

LOCAL_DROP = 0.75  # a term explains its component when the component's own misfit falls to at most this fraction
EXPLAINED = 0.75  # a term that takes 3/4 of its component's own misfit away needs no 2 % drop of the whole misfit


@dataclass(frozen=True, slots=True, eq=False)
class Finding:
    """One physics term the diagnosis added: what, with which parameters, why, and the misfit with it."""

    physics: str
    parameters: Mapping[str, object]
    evidence: str
    misfit_after: float
    component: MismatchComponent
    ruled_out: tuple[tuple[str, float], ...] = ()  # (physics, misfit) of the alternatives fitted and rejected
    local_misfit_before: float = float("nan")  # misfit over the component's own columns, before the term (dB^2)
    local_misfit_after: float = float("nan")  # ... and with it

    def __post_init__(self) -> None:
        object.__setattr__(self, "parameters", MappingProxyType(dict(self.parameters)))

    def to_json(self) -> dict[str, Any]:
        return {"physics": self.physics, "parameters": dict(self.parameters), "evidence": self.evidence,
                "misfit_after": self.misfit_after,
                "local_misfit": {"before": self.local_misfit_before, "after": self.local_misfit_after},
                "location": {"kind": self.component.kind, "order": self.component.order,
                             "frequency_hz": self.component.frequency_hz,
                             "speed_kmh": {"min": self.component.speed_kmh[0], "max": self.component.speed_kmh[1]},
                             "channels": list(self.component.channels), "excess_db": self.component.excess_db,
                             "z": self.component.z, "width_hz": self.component.width_hz}}


@dataclass(frozen=True, slots=True, eq=False)
class DiagnosisResult:
    """Findings ordered by evidence, misfits before/after, the improved config, the comparisons to plot."""

    findings: tuple[Finding, ...]
    misfit_before: float
    misfit_after: float
    config_before: ModelConfig
    config_after: ModelConfig
    before: tuple[Comparison, ...]
    after: tuple[Comparison, ...]
    components: tuple[MismatchComponent, ...]  # located in the first comparison
    unexplained: tuple[MismatchComponent, ...]  # significant components left without an accepted term
    n_simulations: int
    params: Mapping[str, object] = field(default_factory=dict)
    calibration: Calibration | None = None  # the levels of every term refitted after the last finding
    features: tuple[Feature, ...] = ()  # the measured lines and resonances of the first comparison, and what explains each

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))

    @property
    def model_config(self) -> str:
        """The improved config as TOML text (loads back with vibkit.config.parse_config)."""
        return dumps_config(self.config_after)

    def to_json(self) -> dict[str, Any]:
        """The DESIGN.md ``diagnose`` object (plus ``unexplained`` and ``n_simulations``)."""
        return {"misfit_before": self.misfit_before, "misfit_after": self.misfit_after,
                "findings": [f.to_json() for f in self.findings], "model_config": self.model_config,
                "unexplained": [m.describe() for m in self.unexplained], "n_simulations": self.n_simulations,
                "calibration": self.calibration.to_json() if self.calibration is not None else None,
                "recordings": [c.source for c in self.before],
                "structure": [f.to_json() for f in self.features],
                "reference": list(self.params.get("reference", ()))}

    @property
    def misfit_findings(self) -> float:
        """Misfit with the findings added, before the levels were refitted (that of the last finding)."""
        return self.findings[-1].misfit_after if self.findings else self.misfit_before

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame([{"physics": f.physics, "misfit_after": f.misfit_after, "evidence": f.evidence,
                              **{f"param_{k}": v for k, v in f.parameters.items()}} for f in self.findings])


def check_recordings(recordings: Sequence[Recording], config: ModelConfig) -> None:
    """Recordings diagnosed together must share drivetrain and sample rates and hold the response channels."""
    if not recordings:
        raise ParameterError("diagnose needs at least one recording")
    names = [str(r.source_name or f"recording #{i + 1}") for i, r in enumerate(recordings)]
    for r in recordings:
        response_channels(r, config)
    ref = recordings[0]
    chans = response_channels(ref, config)
    for r, n in zip(recordings[1:], names[1:], strict=True):
        for ch in chans:
            if abs(r[ch].fs - ref[ch].fs) > 1e-9 * ref[ch].fs:
                raise ParameterError(f"{n}: channel {ch!r} is sampled at {r[ch].fs:g} Hz but {names[0]} at {ref[ch].fs:g} Hz; "
                                     "recordings compared together (runs diagnosed and their references) must share sample rates")
        d0, d1 = ref.metadata.get("drivetrain"), r.metadata.get("drivetrain")
        if d0 is not None and d1 is not None and str(d0) != str(d1):
            raise ParameterError(f"{n}: drivetrain {d1!r} differs from {names[0]}'s {d0!r}; diagnose recordings of one drivetrain")


def diagnose(recordings: Recording | Sequence[Recording], config: ModelConfig, *, simulator: Simulator | None = None,
             speeds: Sequence[SpeedReference] | None = None, max_terms: int = 3, max_simulations: int = 24, alpha: float = 0.01, min_improvement: float = 0.02,
             calibrate_levels: bool = True, reference: Recording | Sequence[Recording] | None = None,
             reference_config: ModelConfig | None = None, progress: Callable[[str], None] | None = None,
             **compare_options: Any) -> DiagnosisResult:
    """Locate where `config`'s model and the recording(s) disagree, name and add the missing physics, refit.

    Parameters
    ----------
    recordings : Recording or sequence of Recording
        One or more runs of one drivetrain (several torques or speeds give evidence across runs).
    config : ModelConfig
        The analyst's starting model.
    simulator : callable ``(config, rec) -> Recording``, optional
        Default: the built-in model driven by each recording's speed and torque.
    speeds : sequence of SpeedReference, optional
        Wheel speed of each recording (default: ``vibkit.dsp.speed.speed_reference``).
    max_terms : int
        Most terms added.
    max_simulations : int
        Budget of simulations (each candidate fit costs one or two per recording).
    alpha : float
        False-alarm probability of a ridge per map (see :func:`locate`).
    min_improvement : float
        Relative misfit decrease a term must bring to be accepted.
    reference : Recording or sequence of Recording, optional
        Reference run(s) the model should explain (a control run of the same vehicle and sensors): the
        model's rail-excited transfer paths are calibrated on them first
        (:func:`vibkit.compare.transfer.calibrate_transfer`), so that a mismatch hidden in the model's
        broadband error stands out. The starting model (`config_before`, `misfit_before`) includes it.
    reference_config : ModelConfig, optional
        The model of the reference run(s) when it differs from `config` (e.g. its own polygon or
        tacho); default `config`. Its response channels must include those of `config`.
    calibrate_levels : bool
        After the last finding, refit the levels of every term of the model (line amplitudes, mode
        participation per channel; :func:`vibkit.compare.calibrate.calibrate`), kept only when it
        lowers the misfit. The findings are judged before it; `misfit_after` includes it.
    progress : callable, optional
        Called with a short message at each step.
    **compare_options
        Passed to :func:`compare` (frame_s, speed_bin_kmh, ...).

    Returns
    -------
    DiagnosisResult
    """
    recs = [recordings] if isinstance(recordings, Recording) else list(recordings)
    if max_terms < 0 or max_simulations < 1:
        raise ParameterError(f"{max_terms=} must be >= 0 and {max_simulations=} >= 1")
    check_recordings(recs, config)
    say = progress or (lambda _m: None)
    if speeds is not None and len(speeds) != len(recs):
        raise ParameterError(f"speeds holds {len(speeds)} references for {len(recs)} recordings")
    known = dict(enumerate(speeds)) if speeds is not None else {}
    n_sims = 0
    if reference is not None:
        refs = [reference] if isinstance(reference, Recording) else list(reference)
        say(f"calibrating the rail transfer paths on {len(refs)} reference run(s)")
        config = with_reference(config, refs, reference_config=reference_config, like=recs[0])
        n_sims += 2 * len(refs)

    first: dict[int, Comparison] = {}

    def run(cfg: ModelConfig) -> tuple[tuple[Comparison, ...], float, int]:
        out = []
        for i, r in enumerate(recs):
            if i in first:  # the same recording, speed and options: only the model side is made again
                c = recompare(first[i], config=cfg, simulator=simulator)
            else:
                c = first[i] = compare(r, cfg, simulator=simulator, speed=known.get(i), alpha=alpha, **compare_options)
            out.append(c)
        return tuple(out), _misfit(out), len(recs)

    say("simulating the starting model")
    before, mis0, n = run(config)
    n_sims += n
    first_components = locate(before, alpha=alpha)
    first_structure = locate_structure(before, config, alpha=alpha)
    cfg, cur, mis = config, before, mis0
    findings: list[Finding] = []
    handled: list[MismatchComponent] = []
    for _ in range(max_terms):
        # structure before level: the components are the measured lines and resonances the model lacks
        # (vibkit.compare.structure), whatever the level error around them; the level ridges of `locate` are
        # reported as unexplained, never named (a model's transfer paths are off by 5-20 dB)
        comps, _feats = first_structure if cur is before else locate_structure(cur, cfg, alpha=alpha)
        scale = order_scale(cur)
        queue = []
        tq = torque_candidates(cfg, cur)  # evidence across recordings at different torques comes first
        if tq:
            queue.append((tq[0].component, tq))
        for comp in comps:
            if any(_near(comp, h) for h in handled):
                continue
            cands = candidates_for(comp, cfg, cur, scale=scale, context=comps)
            if cands:
                queue.append((comp, cands))
        queue = _one_polygon(queue)
        if not queue:
            break
        accepted = None
        for comp, cands in queue[:3]:
            if n_sims + len(recs) > max_simulations:
                break
            say(f"fitting {', '.join(c.physics for c in cands)} for {comp.describe()}")
            results: list[FitResult] = []
            for cand in cands[:3]:
                if n_sims + len(recs) > max_simulations:
                    break
                try:
                    res = fit_candidate(cand, cfg, recs, cur, run)
                except ParameterError as exc:  # e.g. the model refuses a parameter: the candidate fails
                    log.info("candidate %s failed: %s", cand.physics, exc)
                    continue
                n_sims += res.n_simulations
                results.append(res)
                log.info("candidate %s %s: misfit %.3f (current %.3f), local %.2f -> %.2f", cand.physics, res.parameters,
                         res.misfit, mis, local_misfit(comp, cur), local_misfit(comp, res.comparisons))
            loc0 = local_misfit(comp, cur)
            # a term is accepted when it lowers the whole misfit AND explains its own component: it must take
            # at least a quarter of the misfit over the component's cells away (a term that only makes the
            # component drop below significance while leaving its cells as wrong as before explains nothing)
            # torque_dependent_stiffness is located by a resonance that moves with torque across the runs, a
            # measured shift rather than a ridge noise could make: instead of the 2 % rule it must lower the whole
            # misfit by any amount (its frequency shift also moves the per-channel gains, so the whole misfit
            # follows the level errors elsewhere more than it)
            # the whole misfit averages every cell of every channel and map and hardly sees a component that is
            # narrow, on one channel, or a broad hump at the broadband level (below the floor-referenced signal
            # cells): a term that takes at least EXPLAINED of its component's own misfit away needs the whole
            # misfit lower by any amount only
            def gain_needed(r: FitResult, comp: MismatchComponent = comp, loc0: float = loc0) -> float:
                if r.candidate.physics == "torque_dependent_stiffness":
                    return 0.0
                if local_misfit(comp, r.comparisons) <= (1 - EXPLAINED) * loc0:
                    return 0.0
                return min_improvement

            good = [r for r in results
                    if local_misfit(comp, r.comparisons) <= LOCAL_DROP * loc0 and r.misfit < mis * (1 - gain_needed(r))]
            if good:
                # the rule's first (most specific) candidate wins unless another fits >10 % better
                lowest = min(r.misfit for r in good)
                best = min(good, key=lambda r: (r.misfit > lowest / 0.9, r.candidate.rank, r.misfit))
                accepted = (comp, best, [r for r in results if r is not best])
                break
            handled.append(comp)
        if accepted is None:
            break
        comp, best, others = accepted
        ruled = tuple((r.candidate.physics, r.misfit) for r in others)
        ev = best.candidate.evidence
        if ruled:
            ev += "; ruled out by refit: " + ", ".join(
                f"{r.candidate.physics} (misfit {r.misfit:.1f})" if np.isfinite(r.misfit)
                else f"{r.candidate.physics} ({r.rejected or 'no fit'})" for r in others)
        loc_b, loc_a = local_misfit(comp, cur), local_misfit(comp, best.comparisons)
        ev += (f"; misfit {mis:.1f} -> {best.misfit:.1f} dB^2 with the term ({loc_b:.1f} -> {loc_a:.1f} dB^2 at the "
               "component itself)")
        findings.append(Finding(best.candidate.physics, best.parameters, ev, best.misfit, comp, ruled, loc_b, loc_a))
        handled.append(comp)
        cfg, cur, mis = best.config, best.comparisons, best.misfit
        say(f"added {best.candidate.physics}: misfit {best.misfit:.2f}")
    cal = None
    if calibrate_levels:
        # last, the levels of every term (the known ones and those added) are refitted together: the
        # findings above were judged on the model as given, the written config gets the refitted levels
        say("refitting the levels of the model's terms")
        cal = calibrate(cfg, cur, run, misfit=mis)
        n_sims += cal.n_simulations
        if cal.changes:
            cfg, cur, mis = cal.config, cal.comparisons, cal.misfit
            say(f"refitted {len(cal.changes)} levels: misfit {mis:.2f}")
    left = locate(cur, alpha=alpha) if cur is not before else first_components
    unexplained = tuple(m for m in left if m.sign == "excess")
    return DiagnosisResult(tuple(findings), mis0, mis, config, cfg, before, cur, first_components, unexplained, n_sims,
                           features=tuple(first_structure[1]),
                           params=dict(max_terms=max_terms, max_simulations=max_simulations, alpha=alpha,
                                       min_improvement=min_improvement, calibrate_levels=calibrate_levels,
                                       reference=tuple(sorted({t.reference for t in config.transfer if t.reference})),
                                       **compare_options), calibration=cal)


def _one_polygon(queue: list[tuple[MismatchComponent, list[Candidate]]]) -> list[tuple[MismatchComponent, list[Candidate]]]:
    """The components whose first candidate is a polygon order become one candidate with all their orders.

    A worn wheel is one physical effect with a spectrum of orders (the vocabulary's ``orders`` is a list):
    each order line the model lacks is a line of the same polygon, fitted together, each order with its
    own amplitude. The strongest component carries the term.
    """
    poly = [(i, comp, cands) for i, (comp, cands) in enumerate(queue)
            if cands[0].physics == "wheel_polygonization" and len(cands[0].parameters["orders"]) == 1]
    if len(poly) < 2:
        return queue
    orders = sorted({int(c[0].parameters["orders"][0]) for _, _, c in poly})
    i0, comp0, cands0 = poly[0]
    first = cands0[0]
    evidence = (first.evidence + "; one polygon with the other integer order lines the model lacks: orders "
                + ", ".join(str(o) for o in orders))
    merged = Candidate(first.physics, {**dict(first.parameters), "orders": orders}, evidence, comp0, first.rank)
    drop = {i for i, _, _ in poly[1:]}
    return [(comp, [merged, *cands[1:]]) if i == i0 else (comp, cands)
            for i, (comp, cands) in enumerate(queue) if i not in drop]


def _misfit(comparisons: Sequence[Comparison]) -> float:
    vals = [c.misfit for c in comparisons]
    return float(np.mean(vals)) if vals else 0.0


def _near(a: MismatchComponent, b: MismatchComponent) -> bool:
    if a.kind != b.kind:
        return False
    if a.kind == "order":
        return abs(a.order - b.order) <= 0.006 * a.order + 0.1
    return abs(a.frequency_hz - b.frequency_hz) <= max(0.01 * a.frequency_hz, 6.0)


def local_misfit(comp: MismatchComponent, comparisons: Sequence[Comparison]) -> float:
    """Misfit (dB^2, as in docs/diagnose.md) over the component's columns (+-2 bins) of every channel and recording."""
    tot, n = 0.0, 0
    for cmp in comparisons:
        for c in cmp.channels:
            if comp.width_hz > 0:
                # a hump: the broadband over its window against the model's broadband (its cells lie below the
                # floor-referenced signal cells of the misfit)
                i = int(np.argmin(np.abs(c.frequency_hz - comp.frequency_hz)))
                w = max(2, round(0.5 * comp.width_hz / float(c.frequency_hz[1] - c.frequency_hz[0])))
                sl = slice(max(0, i - w), i + w + 1)
                with np.errstate(divide="ignore", invalid="ignore"):
                    e = 10 * np.log10(c.measured_f[:, sl]) - 10 * np.log10(c.model_f[:, sl])
                ex = np.broadcast_to(2.0 * c.sigma_db[:, None] ** 2, e.shape)
                ok = np.isfinite(e)
                tot += float(np.sum(e[ok] ** 2 - ex[ok]))
                n += int(ok.sum())
                continue
            if comp.kind == "order":
                axis, pm, ps, ref, s1 = c.orders, c.measured_o, c.model_o, c.floor_o, c.sigma_db_o
                i = int(np.argmin(np.abs(axis - comp.order)))
            else:
                axis, pm, ps, ref, s1 = c.frequency_hz, c.measured_f, c.model_f, c.floor_f, c.sigma_db
                i = int(np.argmin(np.abs(axis - comp.frequency_hz)))
            sl = slice(max(0, i - 2), i + 3)
            with np.errstate(divide="ignore", invalid="ignore"):
                e = 10 * np.log10(pm[:, sl]) - 10 * np.log10(np.fmax(ps[:, sl], ref[:, sl]))
            ex = (s1[:, None] ** 2) * np.where(ps[:, sl] > ref[:, sl], 2.0, 1.0)
            ok = np.isfinite(e)
            tot += float(np.sum(e[ok] ** 2 - np.broadcast_to(ex, e.shape)[ok]))
            n += int(ok.sum())
    return max(0.0, tot / n) if n else 0.0

