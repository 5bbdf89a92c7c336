"""The greedy diagnosis: compare, locate, name, add the term, refit, look again.

Loop (docs/diagnose.md): compare every recording with the model driven by its own speed; locate the
mismatch components by structure (vibkit.compare.structure: the lines and resonances the measurement
has and the model lacks, and a resonance that moves with torque across runs); for the strongest
component that has candidates, fit each candidate physics and judge it by the one acceptance rule
(vibkit.compare.acceptance: the component is no longer located, its cells improve by more than the
term's parameters can); the others are named in the evidence as ruled out. Stop
when no component with a candidate remains, after `max_terms` terms, or when the simulation budget is
spent. Last, the levels of every term (line amplitudes, mode participation per channel) are refitted
(vibkit.compare.calibrate).

The stages import one way: _kernels, terms -> overlay -> mismatch -> naming -> structure, modal ->
acceptance -> calibrate -> fit -> transfer -> diagnose.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config import ModelConfig, dumps_config
from ..dsp.speed import SpeedReference
from ..errors import ParameterError
from ..model.simulate import SimulationError
from ..recording import Recording
from . import crossing
from .acceptance import Verdict, judge, local_misfit
from .calibrate import Calibration, calibrate
from .fit import FitResult, fit_candidate
from .mismatch import MismatchComponent, locate
from .modal import ModalEvidence, evidence_text, identify, is_modal, modal_components
from .modal import torque_candidates as modal_torque_candidates
from .naming import Candidate, candidates_for, order_scale, torque_candidates
from .overlay import Comparison, Simulator, check_recordings, compare, recompare
from .structure import Feature, locate_structure, located_at
from .transfer import with_reference

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

# check_recordings (overlay) and local_misfit (acceptance) are re-exported where they were before
__all__ = ["DiagnosisResult", "Finding", "candidate_queue", "check_recordings", "diagnose", "local_misfit"]

log = logging.getLogger(__name__)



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
    # listed modes the measurement places elsewhere, retuned by the same rule as a finding: a parameter of a term
    # the config has (like a participation), not left-out physics, so never a finding (docs/diagnose.md 7)
    corrections: tuple[Finding, ...] = ()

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
                "corrections": [f.to_json() for f in self.corrections],
                "unexplained": [m.describe() for m in self.unexplained], "n_simulations": self.n_simulations,
                "calibration": self.calibration.to_json() if self.calibration is not None else None,
                "recordings": [c.source for c in self.before],
                "structure": [f.to_json() for f in self.features],
                "reference": list(self.params.get("reference", ())),
                "modal": self.params["modal"].to_json() if self.params.get("modal") is not None else None}

    @property
    def misfit_findings(self) -> float:
        """Misfit with the findings (and mode retunes) added, before the levels were refitted: that of the last step."""
        steps = self.params.get("steps") or self.findings  # `steps`: the findings and corrections in the order accepted
        return steps[-1].misfit_after if steps else self.misfit_before

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame([{"physics": f.physics, "misfit_after": f.misfit_after, "evidence": f.evidence,
                              **{f"param_{k}": v for k, v in f.parameters.items()}} for f in self.findings])


def diagnose(recordings: Recording | Sequence[Recording], config: ModelConfig, *, simulator: Simulator | None = None,
             speeds: Sequence[SpeedReference] | None = None, max_terms: int = 3, max_simulations: int = 24, alpha: float = 0.01,
             calibrate_levels: bool = True, reference: Recording | Sequence[Recording] | None = None,
             reference_config: ModelConfig | None = None, progress: Callable[[str], None] | None = None,
             modal: bool = True, **compare_options: Any) -> DiagnosisResult:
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
        Family-wise false-alarm probability of the structure stage per recording
        (:func:`vibkit.compare.structure.locate_structure`), and of the level ridges per map (:func:`locate`).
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
    modal : bool
        Identify the measurement's modes (operational modal analysis, :mod:`vibkit.compare.modal`): a
        pole the config lacks becomes a component, and every frequency candidate says whether a pole
        was identified there. Needs two response channels or more (else no modal evidence).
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
    modes = None
    if modal:
        say("identifying the measured modes (operational modal analysis)")
        modes = identify(before, config)
    cfg, cur, mis = config, before, mis0
    steps: list[Finding] = []  # every accepted term in order: the findings and the retunes of listed modes
    handled: list[MismatchComponent] = []
    for _ in range(max_terms):
        # structure before level: the components are the measured lines and resonances the model lacks
        # (vibkit.compare.structure), whatever the level error around them; the level ridges of `locate` are
        # reported as unexplained, never named (a model's transfer paths are off by 5-20 dB)
        comps, _feats = first_structure if cur is before else locate_structure(cur, cfg, alpha=alpha)
        if modes is not None:  # the poles the model lacks, after the located lines and resonances
            comps = [*comps, *modal_components(modes, cfg, cur, comps)]
        # hook (vibkit.compare.crossing, docs/diagnose.md 3d): a mode only an order line sweeping through it shows, last
        comps = [*comps, *crossing.crossing_components(cur, cfg, comps, alpha=alpha)]
        queue = candidate_queue(cfg, cur, comps, handled, modes=modes)
        if not queue:
            break
        accepted = None
        for comp, cands in queue[:3]:
            if n_sims + len(recs) > max_simulations:
                break
            say(f"fitting {', '.join(c.physics for c in cands)} for {comp.describe()}")
            results: list[tuple[FitResult, Verdict]] = []
            for cand in cands[:3]:
                if n_sims + len(recs) > max_simulations:
                    break
                try:
                    res = fit_candidate(cand, cfg, recs, cur, run)
                except (ParameterError, SimulationError) as exc:  # the model refuses a parameter or the term's
                    # simulation diverges (a rotating wheelset's fitted modal mass): the candidate fails, the rest go on
                    log.info("candidate %s failed: %s", cand.physics, exc)
                    continue
                n_sims += res.n_simulations
                # one rule for every physics (vibkit.compare.acceptance): the detector that located the component
                # no longer finds it and its cells improve by more than the term's parameters can
                verdict = judge(comp, cand.physics, res.parameters, cur, res.comparisons, mis, res.misfit,
                                _relocator(comp, cand, res, alpha))
                results.append((res, verdict))
                log.info("candidate %s %s: misfit %.3f (current %.3f), delta BIC %.1f over %d cells: %s", cand.physics,
                         res.parameters, res.misfit, mis, verdict.delta_bic, verdict.n_cells,
                         "accepted" if verdict.accepted else verdict.reason)
            good = [r for r, v in results if v.accepted]
            if good:
                # the rule's first (most specific) candidate wins unless another fits >10 % better
                lowest = min(r.misfit for r in good)
                best = min(good, key=lambda r: (r.misfit > lowest / 0.9, r.candidate.rank, r.misfit))
                accepted = (comp, best, [(r, v) for r, v in results if r is not best])
                break
            handled.append(comp)
        if accepted is None:
            break
        comp, best, others = accepted
        ruled = tuple((r.candidate.physics, r.misfit) for r, _ in others)
        ev = best.candidate.evidence
        if ruled:
            ev += "; ruled out by refit: " + ", ".join(
                f"{r.candidate.physics} (misfit {r.misfit:.1f}: {v.reason or 'fits worse'})" if np.isfinite(r.misfit)
                else f"{r.candidate.physics} ({r.rejected or 'no fit'})" for r, v in others)
        loc_b, loc_a = local_misfit(comp, cur), local_misfit(comp, best.comparisons)
        ev += (f"; misfit {mis:.1f} -> {best.misfit:.1f} dB^2 with the term ({loc_b:.1f} -> {loc_a:.1f} dB^2 at the "
               "component itself)")
        steps.append(Finding(best.candidate.physics, best.parameters, ev, best.misfit, comp, ruled, loc_b, loc_a))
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
    findings = tuple(f for f in steps if not is_retune(f))
    return DiagnosisResult(findings, mis0, mis, config, cfg, before, cur, first_components, unexplained, n_sims,
                           features=tuple(first_structure[1]), corrections=tuple(f for f in steps if is_retune(f)),
                           params=dict(max_terms=max_terms, max_simulations=max_simulations, alpha=alpha, steps=tuple(steps),
                                       calibrate_levels=calibrate_levels, modal=modes,
                                       reference=tuple(sorted({t.reference for t in config.transfer if t.reference})),
                                       **compare_options), calibration=cal)


def is_retune(step: Finding) -> bool:
    """A listed mode moved to where the measurement places it (``structural_mode`` with ``replaces``).

    The config has that mode: its frequency and damping are parameters of a modelled term, as its participation
    is, and the physics vocabulary names what was *left out*. The retune is judged by the same rule as a finding
    and kept in the improved model, and reported as a correction, never as a finding.
    """
    return step.physics == "structural_mode" and bool(step.parameters.get("replaces"))


def candidate_queue(config: ModelConfig, comparisons: Sequence[Comparison], components: Sequence[MismatchComponent],
                    handled: Sequence[MismatchComponent] = (), *, modes: ModalEvidence | None = None
                    ) -> list[tuple[MismatchComponent, list[Candidate]]]:
    """The components with their ranked candidates, in the order the diagnosis fits them.

    A resonance that moves with torque across the runs comes first, then the structure components
    (strongest first) that have candidates and were not handled yet; a wheel's polygon orders are one
    candidate (:func:`_one_polygon`). With `modes`, the frequency candidates carry what the operational
    modal analysis says at their frequency (:func:`vibkit.compare.modal.evidence_text`).
    """
    scale = order_scale(comparisons)
    queue = []
    tq = torque_candidates(config, comparisons)  # evidence across recordings at different torques comes first
    if not tq and modes is not None:  # the peaks show no shift: a mode the identification tracks may
        tq = modal_torque_candidates(modes, config, comparisons)
        tq = [c for c in tq if not any(_near(c.component, h) for h in handled)]
    if tq:
        queue.append((tq[0].component, tq))
    for comp in components:
        if any(_near(comp, h) for h in handled):
            continue
        cands = candidates_for(comp, config, comparisons, scale=scale, context=components)
        if modes is not None:
            cands = [_with_modal(c, modes) for c in cands]
        cands = [crossing.with_evidence(c) for c in cands]  # hook: which lines crossed it where (docs 3d)
        if cands:
            queue.append((comp, cands))
    if tq and modes is not None and modes.tracked and not tq[0].component.source.startswith("operational"):
        moved = [t for t in modes.tracked if t.shift_pct is not None]
        if moved:
            t = max(moved, key=lambda t: abs(t.shift_pct or 0.0))
            txt = ", ".join(f"{f:.1f} Hz at {lab.replace('_nm', ' N*m')}" for f, lab in zip(t.freq_hz, t.labels, strict=True)
                            if f is not None)
            queue[0] = (queue[0][0], [dataclasses.replace(c, evidence=c.evidence + (
                f"; operational modal analysis tracks a mode {txt} ({t.shift_pct:+.1f} %)")) for c in queue[0][1]])
    return _one_polygon(queue, config.drivetrain.gear_teeth)


_MODAL_PHYSICS = ("structural_mode", "wheelset_flexibility", "torque_dependent_stiffness")


def _with_modal(cand: Candidate, modes: ModalEvidence) -> Candidate:
    """`cand` with what the operational modal analysis says at its component's frequency."""
    comp = cand.component
    if comp.kind != "frequency" or cand.physics not in _MODAL_PHYSICS:
        return cand
    f = float(cand.parameters.get("freq_hz", comp.frequency_hz))  # type: ignore[arg-type]
    txt = evidence_text(modes, f)
    if is_modal(comp):  # located by the identification itself: its words replace the level description
        why = cand.evidence.rsplit("; ", 2)
        return dataclasses.replace(cand, evidence=f"{txt}, and the config has no mode within 2 %; " + "; ".join(why[-1:]))
    return dataclasses.replace(cand, evidence=cand.evidence + "; " + txt) if txt else cand


def _relocator(comp: MismatchComponent, cand: Candidate, res: FitResult, alpha: float) -> Callable[[], bool]:
    """The detector that located `comp`, run on the model with the fitted term: does it still find it?"""
    if cand.physics == "torque_dependent_stiffness" and comp.z != comp.z:  # located by the torque comparison
        return lambda: bool(torque_candidates(res.config, res.comparisons, modelled_too=True))
    if crossing.is_crossing(comp):  # hook (docs 3d): does the crossing detector still find it?
        return lambda: crossing.crossing_located_at(comp, res.comparisons, res.config, alpha=alpha)
    if is_modal(comp):  # located as a pole the config lacked: does the model now hold a mode there?
        return lambda: not any(abs(m.freq_hz - comp.frequency_hz) <= max(0.5 * comp.width_hz, 0.02 * comp.frequency_hz)
                               for m in res.config.modes)
    return lambda: located_at(comp, res.comparisons, res.config, alpha=alpha)


def _one_polygon(queue: list[tuple[MismatchComponent, list[Candidate]]],
                 z_teeth: int) -> list[tuple[MismatchComponent, list[Candidate]]]:
    """The components whose first candidate is a polygon order become one candidate with all their orders.

    A worn wheel is one physical effect with a spectrum of orders (the vocabulary's ``orders`` is a list):
    each order line the model lacks is a line of the same polygon, fitted together, each order with its
    own amplitude. The strongest component carries the term.
    """
    poly = [(i, comp, cands) for i, (comp, cands) in enumerate(queue)
            if cands[0].physics == "wheel_polygonization" and len(cands[0].parameters["orders"]) == 1]
    if len(poly) < 2:
        return queue
    # an order h Z +- N of a polygon order N is the polygon's intermodulation with the mesh (the contact force
    # modulates the mesh force), not a polygon order of its own: it appears with N
    orders: list[int] = []
    mixed: list[int] = []
    for n in sorted({int(c[0].parameters["orders"][0]) for _, _, c in poly}):
        if any(n in (h * z_teeth - m, h * z_teeth + m) for m in orders for h in range(1, 5)):
            mixed.append(n)
        else:
            orders.append(n)
    i0, comp0, cands0 = poly[0]
    first = cands0[0]
    evidence = (first.evidence + "; one polygon with the integer order lines the model lacks: orders "
                + ", ".join(str(o) for o in orders))
    if mixed:
        evidence += (f" (the lines at {', '.join(str(o) for o in mixed)} are mesh harmonics +- these orders: the "
                     "polygon's intermodulation with the mesh)")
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
