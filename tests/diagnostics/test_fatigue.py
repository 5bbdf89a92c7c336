"""Rainflow (ASTM E1049-85 5.4.4), S-N damage, equivalent range, strain/stress handling."""

from __future__ import annotations

import math

import fatpack
import numpy as np
import pytest
import rainflow
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vibkit.diagnostics import _rainflow
from vibkit.diagnostics.fatigue import (
    fatigue_damage,
    goodman_range,
    rainflow_cycles,
    stress_history_mpa,
)
from vibkit.dsp.speed import SpeedReference
from vibkit.errors import ParameterError
from vibkit.recording import Channel
from vibkit.report.diagnostics import report_section
from vibkit.standards import astm_e1049
from vibkit.standards.sn_curves import SNCurve, cast_aluminium, en1999, eurocode3


def _table(c) -> dict[float, float]:
    r, n = c.range_counts()
    return dict(zip(r.tolist(), n.tolist(), strict=True))


def test_astm_example_cycle_table_exactly() -> None:
    # ASTM E1049-85 5.4.4 worked example: {3: .5, 4: 1.5, 6: .5, 8: 1, 9: .5}, 4.0 cycles
    c = rainflow_cycles(astm_e1049.EXAMPLE_HISTORY)
    assert _table(c) == astm_e1049.EXAMPLE_CYCLES
    assert c.total_cycles == 4.0
    # the one full cycle is E-F (-1 <-> 3, mean 1); every other count is a half
    full = c.count == 1.0
    assert c.range[full].tolist() == [4.0] and c.mean[full].tolist() == [1.0]
    assert c.i_start[full].tolist() == [4] and c.i_end[full].tolist() == [5]


def test_astm_repeating_history() -> None:
    # 5.4.5: start at the largest extreme (+5) and close the loop -> full cycles 9, 7, 4, 3
    # (the 3-point count leaves 5, -4, 5 as two half cycles of 9 = one cycle)
    h = [5.0, -1, 3, -4, 4, -2, 1, -3, 5]
    assert _table(rainflow_cycles(h)) == astm_e1049.EXAMPLE_REPEATING_CYCLES


def test_per_cycle_output_equals_rainflow_extract_cycles() -> None:
    rng = np.random.default_rng(7)
    for trial in range(40):
        y = rng.normal(size=int(rng.integers(3, 3000))) * 10
        if trial % 2:  # quantised: plateaus and repeated levels
            y = np.round(y)
        c = rainflow_cycles(y)
        ours = sorted(zip(c.range.tolist(), c.mean.tolist(), c.count.tolist(), c.i_start.tolist(), c.i_end.tolist(),
                          strict=True))
        assert ours == sorted(rainflow.extract_cycles(y))


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.integers(3, 400), elements=st.integers(-20, 20).map(float)))
def test_counts_equal_rainflow_package(y: np.ndarray) -> None:
    # identical (range, count) table, plateaus included
    assert _table(rainflow_cycles(y)) == dict(rainflow.count_cycles(y))


def test_equals_fatpack_at_full_resolution() -> None:
    # fatpack's 4-point method on the same (unquantised) reversals: its closed cycles are our full
    # cycles and its residue's consecutive ranges are our half cycles. fatpack.find_reversals(k=64)
    # would quantise the load into 64 classes; it is not used.
    rng = np.random.default_rng(11)
    for _ in range(30):
        y = rng.normal(size=2000)
        rev = y[_rainflow.reversal_indices(y)]
        cyc, res = fatpack.find_rainflow_cycles(rev)
        c = rainflow_cycles(y)
        full = c.count == 1.0
        a = np.sort(np.abs(cyc[:, 1] - cyc[:, 0]))
        np.testing.assert_array_equal(np.sort(c.range[full]), a)
        np.testing.assert_array_equal(np.sort(c.range[~full]), np.sort(np.abs(np.diff(res))))


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.integers(3, 200), elements=st.floats(-100, 100)), st.integers(2, 4))
def test_plateaus_do_not_change_counts(y: np.ndarray, k: int) -> None:
    # REFERENCE 9.3: repeating every sample k times must not change the cycle table
    assert _table(rainflow_cycles(np.repeat(y, k))) == _table(rainflow_cycles(y))


def test_constant_amplitude_damage_is_n_over_N() -> None:
    # 10000 samples alternating 0/120 MPa -> 9999 half cycles of 120 MPa = 4999.5 cycles;
    # EC3 FAT 90: N(120) = 2e6 (90/120)^3 -> D = 4999.5 / N exactly (float rounding only)
    x = Channel("S", np.tile([0.0, 120.0], 5000), 200.0, "MPa", "stress")
    sn = eurocode3(90)
    r = fatigue_damage(x, sn=sn)
    n_fail = 2e6 * (90 / 120) ** 3
    assert r.cycles.total_cycles == 4999.5
    assert r.damage == pytest.approx(4999.5 / n_fail, rel=1e-12)
    # one slope in play: D = n_eq S_eq^3 / C (REFERENCE 2.4)
    assert r.equivalent_range_mpa == pytest.approx(120 * (4999.5 / 2e6) ** (1 / 3), rel=1e-12)
    assert r.damage_per_hour == pytest.approx(r.damage / (x.duration / 3600))


def _strain_sine(range_mpa: float, n_cycles: int, *, fs: float = 1000.0, f: float = 50.0) -> Channel:
    """A strain-gauge sine whose stress range is `range_mpa` on E = 75 GPa: amplitude range/2/E."""
    t = np.arange(round(n_cycles * fs / f) + 1) / fs  # whole periods, both ends at the zero
    eps = range_mpa * 1e6 / 2 / 75e9 * np.sin(2 * np.pi * f * t + np.pi / 2)  # starts at a peak
    return Channel("GB_SG", eps * 1e6, fs, "ustrain", "strain")


@pytest.mark.parametrize(("range_mpa", "n_expected"), [
    # EN 1999-1-3 71-7 by hand: above the knee N = 2e6 (71/S)^7
    (100.0, 2e6 * (71 / 100) ** 7),          # 1.819e5 cycles
    # between the knee (62.29 MPa at 5e6) and the cut-off (44.65 MPa at 1e8): N = 5e6 (S_D/S)^9,
    # S_D = 71 (2/5)^(1/7) = 62.289 MPa
    (50.0, 5e6 * (71 * 0.4 ** (1 / 7) / 50) ** 9),   # 3.61e7 cycles
])
def test_default_cast_aluminium_damage_is_n_over_N_by_hand(range_mpa: float, n_expected: float) -> None:
    """A constant-amplitude strain sine of known stress range gives n cycles (2000 full cycles:
    the 4000 reversal-to-reversal ranges of 5.4.4 are half cycles, 1 of the 4000 halves being the
    peak-to-first-valley at the start) and damage n / N(S) on the default curve, exactly."""
    x = _strain_sine(range_mpa, 2000)
    r = fatigue_damage(x)  # default: cast aluminium housing, EN 1999-1-3 71-7
    assert r.sn_curve.name == "cast aluminium housing: EN 1999-1-3 71-7"
    np.testing.assert_allclose(r.cycles.range, range_mpa, rtol=1e-9)  # sampled at its peaks
    assert r.cycles.total_cycles == 2000.0
    assert float(r.sn_curve.cycles_to_failure(range_mpa)) == pytest.approx(n_expected, rel=1e-12)
    assert r.damage == pytest.approx(2000.0 / n_expected, rel=1e-9)
    # life: D per hour from the record's length (40 s at 50 Hz)
    assert r.life_hours == pytest.approx((x.duration / 3600) / r.damage, rel=1e-12)


def test_cast_aluminium_cutoff_and_haibach_by_hand() -> None:
    """40 MPa lies below the EN 1999 cut-off (44.65 MPa): no damage. With Haibach (2m-1 = 13 beyond
    the knee, no cut-off) it does: N = 5e6 (62.289/40)^13 = 1.58e9."""
    x = _strain_sine(40.0, 2000)
    assert fatigue_damage(x).damage == 0.0
    hb = fatigue_damage(x, sn=en1999(71, 7, beyond_knee="haibach"))
    n = 5e6 * (71 * 0.4 ** (1 / 7) / 40) ** 13
    assert hb.damage == pytest.approx(2000 / n, rel=1e-9)
    assert cast_aluminium(beyond_knee="haibach").m2 == 13.0


def test_below_cutoff_no_damage() -> None:
    x = Channel("S", np.tile([0.0, 30.0], 100), 200.0, "MPa", "stress")
    assert fatigue_damage(x, sn=eurocode3(90)).damage == 0.0


def test_strain_channel_via_E() -> None:
    # 100 ustrain range on E = 75 GPa -> 7.5 MPa range
    x = Channel("SG1", np.tile([0.0, 100.0], 50), 100.0, "ustrain", "strain")
    s = stress_history_mpa(x)
    assert s.max() == pytest.approx(7.5)
    r = fatigue_damage(x, sn=SNCurve("lin", 7.5, 1e3, 4.0))
    assert r.damage == pytest.approx(r.cycles.total_cycles / 1e3)
    assert stress_history_mpa(x, youngs_modulus_pa=210e9).max() == pytest.approx(21.0)
    with pytest.raises(ParameterError, match=r"youngs_modulus_pa=0.0 must be > 0 Pa"):
        stress_history_mpa(x, youngs_modulus_pa=0.0)


def test_stress_unit_conversion() -> None:
    x = Channel("S", np.array([0.0, 2e6, 0.0]), 10.0, "kPa", "stress")
    assert stress_history_mpa(x).max() == pytest.approx(2000.0)


def test_channel_without_stress_or_strain_unit() -> None:
    x = Channel("GB_Z", np.zeros(10), 100.0, "m/s^2", "acceleration")
    with pytest.raises(ParameterError, match=r"channel 'GB_Z': unit 'm/s\^2' is not a stress .* or strain"):
        fatigue_damage(x)


def test_goodman() -> None:
    # S_eq = S / (1 - Sm/Su): 100 MPa range at mean 100 with Su 300 -> 150; compressive mean unchanged
    np.testing.assert_allclose(goodman_range([100.0, 100.0], [100.0, -50.0], ultimate_mpa=300.0), [150.0, 100.0])
    with pytest.raises(ParameterError, match=r"reaches ultimate_mpa=300.0"):
        goodman_range([10.0], [300.0], ultimate_mpa=300.0)
    with pytest.raises(ParameterError, match=r"ultimate_mpa=-1.0 must be > 0 MPa"):
        goodman_range([10.0], [0.0], ultimate_mpa=-1.0)
    x = Channel("S", np.tile([50.0, 150.0], 500), 100.0, "MPa", "stress")
    sn = SNCurve("lin", 100.0, 1e6, 5.0)
    plain = fatigue_damage(x, sn=sn)
    corr = fatigue_damage(x, sn=sn, goodman_ultimate_mpa=300.0)
    assert corr.damage == pytest.approx(plain.damage * 1.5 ** 5)  # range x1.5 -> damage x1.5^m


def test_damage_per_km() -> None:
    # 100 s at a constant 180 km/h = 5 km
    x = Channel("S", np.tile([0.0, 120.0], 5000), 100.0, "MPa", "stress")
    sp = SpeedReference.from_speed_kmh([0.0, 100.0], [180.0, 180.0], wheel_radius_m=0.43)
    r = fatigue_damage(x, sn=eurocode3(90), speed=sp)
    assert r.distance_km == pytest.approx(5.0, rel=1e-9)
    assert r.damage_per_km == pytest.approx(r.damage / 5.0)


def test_nan_samples_split_and_warn() -> None:
    y = np.array([0.0, 5, 0, 5, np.nan, 0, 5, 0])
    with pytest.warns(UserWarning, match=r"1 NaN/inf samples of 8"):
        c = rainflow_cycles(y)
    # two stretches [0,5,0,5] and [0,5,0]: 3 + 2 half cycles of 5
    assert _table(c) == {5.0: 2.5}
    assert c.params["n_nan"] == 1


def test_frame_and_json_and_report_section() -> None:
    x = Channel("S", np.sin(np.linspace(0, 60, 3000)) * 80 + 20, 100.0, "MPa", "stress")
    r = fatigue_damage(x)
    df = r.to_frame()
    assert df["damage"].sum() == pytest.approx(r.damage)
    j = r.to_json()
    assert {"channel", "cycles", "damage", "equivalent_range", "sn_curve"} <= set(j)
    assert sum(c["count"] for c in j["cycles"]) == pytest.approx(r.cycles.total_cycles)
    sec = report_section(r)
    assert isinstance(r.to_report_section()["figure"], str)
    assert sec["title"].startswith("Fatigue") and callable(sec["figure"])
    ax = sec["figure"]()
    assert "range" in ax.get_ylabel().lower()
    counts, _re, _me = r.cycles.matrix(n_range_bins=8, n_mean_bins=4)
    assert counts.sum() == pytest.approx(r.cycles.total_cycles) and counts.shape == (8, 4)
    with pytest.raises(ParameterError, match=r"n_range_bins=0"):
        r.cycles.matrix(n_range_bins=0)
    with pytest.raises(ParameterError, match=r"n_eq=0.0 must be > 0"):
        fatigue_damage(x, n_eq=0.0)
    assert math.isfinite(r.life_hours)


def test_report_table_places_the_cycles_in_seconds() -> None:
    """The report's table of the most damaging cycles gives their start and end in s from the record's start."""
    import numpy as np

    from vibkit.diagnostics.fatigue import fatigue_damage
    from vibkit.recording import Channel

    fs, t0 = 200.0, 5.0
    x = Channel("S", 60.0 * np.sin(2 * np.pi * np.arange(4000) / 400.0), fs, "MPa", "stress", start_time=t0)
    r = fatigue_damage(x)
    table = r.to_report_section()["table"]
    assert "i_start" not in table and "t_start_s" in table
    full = r.to_frame().loc[table.index]
    np.testing.assert_allclose(table["t_start_s"], t0 + full["i_start"] / fs)
    np.testing.assert_allclose(table["t_end_s"], t0 + full["i_end"] / fs)
    assert table["t_end_s"].max() <= t0 + 4000 / fs
