"""Rainflow fatigue of housing stress: ASTM E1049 cycles, S-N curve, Palmgren-Miner damage.

Pipeline: stress history in MPa (a stress channel; a strain channel times Young's modulus E;
or a simulated stress channel, which is the same form) -> reversals -> ASTM E1049-85 5.4.4
three-point rainflow (half cycles counted 0.5, residue as half cycles; numba kernel) -> optional
Goodman mean-stress correction -> Miner sum D = sum n_i / N(S_i) on an S-N curve
(:mod:`vibkit.standards.sn_curves`) -> damage-equivalent range, damage per hour and per km.

Counts are exact: no load-class quantisation (fatpack's ``find_reversals(k=64)`` merges ranges
into 64 classes; vibkit never does that). A rainflow *matrix* bins cycles only for display.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import units
from ..dsp.speed import SpeedReference
from ..errors import ParameterError
from ..recording import Channel
from ..standards.sn_curves import SNCurve, cast_aluminium
from . import _rainflow

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["CAST_ALUMINIUM_E_PA", "FatigueResult", "RainflowCycles", "fatigue_damage",
           "goodman_range", "rainflow_cycles", "stress_history_mpa"]

#: Young's modulus of the cast aluminium housing (seed 001: E = 75 GPa).
CAST_ALUMINIUM_E_PA = 75e9


@dataclass(frozen=True, slots=True, eq=False)
class RainflowCycles:
    """Rainflow cycles of one history (ASTM E1049-85 5.4.4).

    Attributes
    ----------
    range, mean : ndarray, shape (n_cycles,)
        Range (peak to valley) and mean of each counted cycle, in `unit`.
    count : ndarray, shape (n_cycles,)
        1.0 for a full cycle, 0.5 for a half cycle.
    i_start, i_end : ndarray of int, shape (n_cycles,)
        Sample indices of the cycle's two reversals.
    unit, channel : str
    params : Mapping
    """

    range: NDArray[np.float64]
    mean: NDArray[np.float64]
    count: NDArray[np.float64]
    i_start: NDArray[np.int64]
    i_end: NDArray[np.int64]
    unit: str = ""
    channel: str = ""
    params: Mapping[str, object] = field(default_factory=dict)

    @property
    def total_cycles(self) -> float:
        return float(self.count.sum())

    @property
    def n_half(self) -> int:
        return int(np.count_nonzero(self.count == 0.5))

    def range_counts(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Distinct ranges (sorted) and their summed counts (like ``rainflow.count_cycles``)."""
        r, inv = np.unique(self.range, return_inverse=True)
        return r, np.bincount(inv, weights=self.count, minlength=r.size)

    def aggregated(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Distinct (range, mean) pairs and summed counts: lossless, smaller than the cycle list."""
        if self.range.size == 0:
            e = np.empty(0)
            return e, e, e
        rm = np.stack([self.range, self.mean], axis=1)
        u, inv = np.unique(rm, axis=0, return_inverse=True)
        return u[:, 0], u[:, 1], np.bincount(inv.ravel(), weights=self.count, minlength=u.shape[0])

    def matrix(self, *, n_range_bins: int = 32, n_mean_bins: int = 32) -> tuple[NDArray, NDArray, NDArray]:
        """Rainflow matrix (counts binned by range and mean) for display: (counts, range_edges, mean_edges)."""
        if n_range_bins < 1 or n_mean_bins < 1:
            raise ParameterError(f"{n_range_bins=} and {n_mean_bins=} must be >= 1")
        rmax = float(self.range.max()) if self.range.size else 1.0
        lo, hi = (float(self.mean.min()), float(self.mean.max())) if self.mean.size else (-1.0, 1.0)
        if hi <= lo:
            lo, hi = lo - 0.5, hi + 0.5
        r_edges = np.linspace(0.0, rmax if rmax > 0 else 1.0, n_range_bins + 1)
        m_edges = np.linspace(lo, hi, n_mean_bins + 1)
        counts, _, _ = np.histogram2d(self.range, self.mean, bins=(r_edges, m_edges), weights=self.count)
        return counts, r_edges, m_edges

    def to_frame(self) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame({"range": self.range, "mean": self.mean, "count": self.count,
                             "i_start": self.i_start, "i_end": self.i_end})


def _as_array(x: Channel | ArrayLike) -> tuple[NDArray[np.float64], str, str]:
    if isinstance(x, Channel):
        return x.values, x.unit, x.name
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise ParameterError(f"history must be 1-D, got shape {a.shape}")
    return a, "", ""


def rainflow_cycles(x: Channel | ArrayLike) -> RainflowCycles:
    """Rainflow cycles of a load history by ASTM E1049-85 clause 5.4.4 [1]_.

    Parameters
    ----------
    x : Channel or array_like, shape (n,)
        Load history (stress, strain, force, acceleration...). NaN samples split the history:
        each finite stretch is counted on its own (its residue as half cycles) and a warning
        says how many samples were NaN.

    Returns
    -------
    RainflowCycles
        Cycles in the input's unit; half cycles have count 0.5, as the standard says.

    References
    ----------
    .. [1] ASTM E1049-85 (2017), Standard Practices for Cycle Counting in Fatigue Analysis, 5.4.4.

    Examples
    --------
    >>> from vibkit.standards.astm_e1049 import EXAMPLE_HISTORY
    >>> r, c = rainflow_cycles(EXAMPLE_HISTORY).range_counts()
    >>> dict(zip(r.tolist(), c.tolist()))
    {3.0: 0.5, 4.0: 1.5, 6.0: 0.5, 8.0: 1.0, 9.0: 0.5}
    """
    a, unit, name = _as_array(x)
    bad = ~np.isfinite(a)
    parts: list[tuple[int, NDArray[np.float64]]] = []
    if bad.any():
        nbad = int(bad.sum())
        warnings.warn(f"rainflow {name or 'history'}: {nbad} NaN/inf samples of {a.size}; finite stretches "
                      "between them are counted separately", UserWarning, stacklevel=2)
        edges = np.flatnonzero(np.diff(np.concatenate([[1], bad.view(np.int8), [1]])))
        for s, e in zip(edges[::2], edges[1::2], strict=True):
            if e - s >= 2:
                parts.append((int(s), a[s:e]))
    else:
        parts.append((0, a))
    outs = []
    for off, seg in parts:
        seg = np.ascontiguousarray(seg)
        rng, mean, cnt, i0, i1 = _rainflow.count_cycles(seg, _rainflow.reversal_indices(seg))
        if off:
            i0, i1 = i0 + off, i1 + off
        outs.append((rng, mean, cnt, i0, i1))
    if len(outs) == 1:
        cols = list(outs[0])
    elif outs:
        cols = [np.concatenate([o[k] for o in outs]) for k in range(5)]
    else:
        cols = [np.empty(0), np.empty(0), np.empty(0), np.empty(0, np.int64), np.empty(0, np.int64)]
    return RainflowCycles(cols[0], cols[1], cols[2], cols[3], cols[4], unit, name,
                          MappingProxyType({"method": "ASTM E1049-85 5.4.4", "half_cycle_count": 0.5,
                                            "n_samples": int(a.size), "n_nan": int(bad.sum())}))


def stress_history_mpa(ch: Channel, *, youngs_modulus_pa: float = CAST_ALUMINIUM_E_PA) -> NDArray[np.float64]:
    """Stress in MPa from a stress channel, or from a strain channel times E (uniaxial, sigma = E eps).

    Raises
    ------
    ParameterError
        When the channel's unit is neither a stress nor a strain unit of the unit table.
    """
    q = units.quantity(ch.unit)
    if q == "stress":
        return ch.values * units.conversion_factor(ch.unit, "MPa")
    if q == "strain":
        if not (math.isfinite(youngs_modulus_pa) and youngs_modulus_pa > 0):
            raise ParameterError(f"{youngs_modulus_pa=} must be > 0 Pa")
        return ch.values * (units.conversion_factor(ch.unit, "strain") * youngs_modulus_pa / 1e6)
    raise ParameterError(f"channel {ch.name!r}: unit {ch.unit!r} is not a stress (MPa, Pa...) or strain "
                         "(strain, ustrain) unit; fatigue needs stress, or strain and E")


def goodman_range(s_range: ArrayLike, s_mean: ArrayLike, *, ultimate_mpa: float) -> NDArray[np.float64]:
    """Goodman equivalent zero-mean range: S / (1 - S_m / S_u) for tensile means, S for S_m <= 0.

    Compressive means are not credited (conservative, common practice).
    """
    if not (math.isfinite(ultimate_mpa) and ultimate_mpa > 0):
        raise ParameterError(f"{ultimate_mpa=} must be > 0 MPa")
    s = np.asarray(s_range, float)
    m = np.clip(np.asarray(s_mean, float), 0.0, None)
    if np.any(m >= ultimate_mpa):
        raise ParameterError(f"a cycle's mean stress {float(m.max()):.1f} MPa reaches {ultimate_mpa=}: "
                             "Goodman correction undefined (static failure)")
    return s / (1.0 - m / ultimate_mpa)


@dataclass(frozen=True, slots=True, eq=False)
class FatigueResult:
    """Miner damage of one stress history.

    Attributes
    ----------
    channel : str
    cycles : RainflowCycles
        Cycles of the stress history in MPa (uncorrected means and ranges).
    damage_ranges_mpa : ndarray
        Ranges used for damage (Goodman-corrected when asked; else `cycles.range`).
    sn_curve : SNCurve
    damage : float
        Palmgren-Miner sum over the record (half cycles weigh 0.5).
    equivalent_range_mpa : float
        Damage-equivalent range at `n_eq` cycles, (sum n_i S_i^m / n_eq)^(1/m) with m = the
        curve's first slope m1 (REFERENCE 2.4); with a knee/cut-off the Miner sum `damage` is the
        damage measure, the equivalent range a load-severity figure.
    n_eq : float
    duration_s : float
    damage_per_hour : float
    distance_km, damage_per_km : float or None
        When a speed reference covers the record.
    params : Mapping
    """

    channel: str
    cycles: RainflowCycles
    damage_ranges_mpa: NDArray[np.float64]
    sn_curve: SNCurve
    damage: float
    equivalent_range_mpa: float
    n_eq: float
    duration_s: float
    damage_per_hour: float
    distance_km: float | None
    damage_per_km: float | None
    params: Mapping[str, object] = field(default_factory=dict)

    @property
    def life_hours(self) -> float:
        return math.inf if self.damage_per_hour == 0 else 1.0 / self.damage_per_hour

    def to_frame(self) -> pd.DataFrame:
        df = self.cycles.to_frame()
        df["damage_range"] = self.damage_ranges_mpa
        df["cycles_to_failure"] = self.sn_curve.cycles_to_failure(self.damage_ranges_mpa)
        df["damage"] = df["count"] / df["cycles_to_failure"]
        return df

    def to_json(self) -> dict[str, Any]:
        r, m, c = self.cycles.aggregated()
        return {"channel": self.channel, "unit": "MPa",
                "cycles": [{"range": a, "mean": b, "count": n} for a, b, n in zip(r.tolist(), m.tolist(), c.tolist(), strict=True)],
                "damage": self.damage, "equivalent_range": self.equivalent_range_mpa, "n_eq": self.n_eq,
                "sn_curve": self.sn_curve.to_json(), "total_cycles": self.cycles.total_cycles,
                "duration_s": self.duration_s, "damage_per_hour": self.damage_per_hour,
                "distance_km": self.distance_km, "damage_per_km": self.damage_per_km,
                "params": dict(self.params)}

    def to_report_section(self) -> dict[str, Any]:
        """Title, one-paragraph summary, a table and the figure name (a function of vibkit.report.diagnostics) for the HTML report."""
        km = "" if self.damage_per_km is None else f", {self.damage_per_km:.3g} per km"
        return {"title": f"Fatigue - {self.channel}",
                "summary": (f"{self.cycles.total_cycles:.1f} rainflow cycles (ASTM E1049 5.4.4); Miner damage "
                            f"{self.damage:.3g} on {self.sn_curve.name} ({self.damage_per_hour:.3g} per hour{km}); "
                            f"damage-equivalent range {self.equivalent_range_mpa:.2f} MPa at {self.n_eq:.0e} cycles."),
                "table": self._report_table(),
                "figure": "plot_rainflow_matrix"}

    def _report_table(self) -> pd.DataFrame:
        """The 20 most damaging cycles, each placed in time (s from the record's start) rather than by sample index."""
        df = self.to_frame().nlargest(20, "damage")
        fs, t0 = self.params.get("fs"), float(self.params.get("start_time_s", 0.0) or 0.0)  # type: ignore[arg-type]
        if fs:
            df.insert(3, "t_start_s", t0 + df.pop("i_start") / float(fs))  # type: ignore[arg-type]
            df.insert(4, "t_end_s", t0 + df.pop("i_end") / float(fs))  # type: ignore[arg-type]
        return df



def _distance_km(speed: SpeedReference, t0: float, t1: float, name: str) -> float:
    """Distance over [t0, t1] in km; the reference's end speeds are held over a short overhang
    (up to 2 reference intervals or 1 s: a sampled speed channel ends one interval early)."""
    a, b = max(t0, speed.t_start), min(t1, speed.t_end)
    revs = float(np.diff(speed.wheel_revs_at([a, b]))[0]) if b > a else 0.0
    over_lo, over_hi = max(0.0, speed.t_start - t0), max(0.0, t1 - speed.t_end)
    hold = max(1.0, 2.0 * float(np.median(np.diff(speed.t))))
    if over_lo > hold or over_hi > hold:
        warnings.warn(f"speed reference {speed.t_start:.2f}-{speed.t_end:.2f} s does not cover channel {name!r} "
                      f"({t0:.2f}-{t1:.2f} s): distance from the covered part only", UserWarning, stacklevel=3)
    else:
        revs += over_lo * float(speed.wheel_hz[0]) + over_hi * float(speed.wheel_hz[-1])
    return revs * 2 * np.pi * speed.wheel_radius_m / 1000.0


def fatigue_damage(x: Channel, *, sn: SNCurve | None = None, youngs_modulus_pa: float = CAST_ALUMINIUM_E_PA,
                   goodman_ultimate_mpa: float | None = None, speed: SpeedReference | None = None,
                   n_eq: float = 2e6) -> FatigueResult:
    """Palmgren-Miner fatigue damage of a stress (or strain) channel.

    Parameters
    ----------
    x : Channel
        Stress channel (any stress unit), or strain channel (``strain``/``ustrain``) converted with
        `youngs_modulus_pa`; a simulated stress channel works the same.
    sn : SNCurve, optional
        S-N curve on stress ranges in MPa; default :func:`~vibkit.standards.sn_curves.cast_aluminium`.
    youngs_modulus_pa : float
        E for strain channels (default 75 GPa, the cast aluminium housing of seed 001).
    goodman_ultimate_mpa : float, optional
        Ultimate tensile strength for the Goodman mean-stress correction; None: no correction.
    speed : SpeedReference, optional
        When given, distance travelled over the record and damage per km.
    n_eq : float
        Reference cycle count of the damage-equivalent range (default 2e6, the FAT reference).

    Returns
    -------
    FatigueResult

    Examples
    --------
    >>> import numpy as np
    >>> from vibkit.recording import Channel
    >>> from vibkit.standards.sn_curves import eurocode3
    >>> x = Channel("S", np.tile([0.0, 90.0], 1000), 100.0, "MPa", "stress")
    >>> r = fatigue_damage(x, sn=eurocode3(90))
    >>> r.cycles.total_cycles   # 1999 reversal-to-reversal ranges, all half cycles by 5.4.4
    999.5
    >>> round(r.damage * 2e6, 6)   # n / N(90 MPa) with N = 2e6
    999.5
    """
    sn = cast_aluminium() if sn is None else sn
    if not (math.isfinite(n_eq) and n_eq > 0):
        raise ParameterError(f"{n_eq=} must be > 0 cycles")
    s = stress_history_mpa(x, youngs_modulus_pa=youngs_modulus_pa)
    cyc = rainflow_cycles(x.with_values(s, unit="MPa"))
    dr = cyc.range if goodman_ultimate_mpa is None else goodman_range(cyc.range, cyc.mean, ultimate_mpa=goodman_ultimate_mpa)
    damage = sn.damage(dr, cyc.count)
    s_eq = float((np.sum(cyc.count * dr ** sn.m1) / n_eq) ** (1.0 / sn.m1)) if dr.size else 0.0
    duration = x.duration
    per_hour = damage / (duration / 3600.0)
    dist = per_km = None
    if speed is not None:
        dist = _distance_km(speed, x.start_time, x.end_time, x.name)
        per_km = damage / dist if dist > 0 else None
    params = {"sn_curve": sn.name, "youngs_modulus_pa": youngs_modulus_pa if units.quantity(x.unit) == "strain" else None,
              "source_unit": x.unit, "goodman_ultimate_mpa": goodman_ultimate_mpa, "n_eq": n_eq,
              "half_cycle_weight": 0.5, "equivalent_range_slope": sn.m1, "rainflow": "ASTM E1049-85 5.4.4",
              "fs": x.fs, "start_time_s": x.start_time}
    return FatigueResult(x.name, cyc, dr, sn, damage, s_eq, n_eq, duration, per_hour, dist, per_km,
                         MappingProxyType(params))
