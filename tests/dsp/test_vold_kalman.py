"""Vold–Kalman order extraction against analytic run-ups (vibkit.dsp.vold_kalman, orders --extract)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse.linalg as spl

from vibkit.cli import main
from vibkit.dsp.speed import SpeedReference
from vibkit.dsp.vold_kalman import (
    extract_orders,
    normal_matrix,
    remove_orders,
    time_constant_s,
    vold_kalman_envelopes,
    weighting,
)
from vibkit.errors import ParameterError
from vibkit.io import store
from vibkit.recording import Channel, Recording
from vibkit.testing import tacho_channel

FS = 2000.0
T = 20.0


def _linear(f0: float, f1: float) -> SpeedReference:
    return SpeedReference.from_profile([0.0, T], [f0, f1], wheel_radius_m=0.43)


def _t() -> np.ndarray:
    return np.arange(round(T * FS)) / FS


def test_banded_solution_is_the_sparse_normal_equations() -> None:
    """The band-stored joint system is exactly the scipy.sparse normal matrix.

    The residual of the banded solution in the sparse system is at rounding level (1e-8 relative: one
    wrong band entry leaves a residual of order 1). Its distance to spsolve's solution is bounded by
    the conditioning, not by 1e-8: cond(M) = 4.9e9 here (r^2 = 6.8e6, 16 r^2 over the smallest
    eigenvalue near 1), so two backward-stable solvers may differ by up to cond * eps = 5e-7 relative;
    measured, spsolve is itself 1.5e-8 off the exact solution (refined in extended precision), the
    banded Cholesky 3.3e-9 off it.
    """
    rng = np.random.default_rng(0)
    n = 400
    t = np.arange(n) / 1000.0
    cyc = np.vstack([50 * t, 53 * t + 0.3 * t * t, 70 * t])
    y = rng.normal(size=n)
    r = weighting(5.0, 1000.0)
    rhs = (np.exp(-2j * np.pi * cyc) * y).T.reshape(-1)
    m = normal_matrix(cyc, r).tocsc()
    ref = spl.spsolve(m, rhs).reshape(n, 3).T
    got = vold_kalman_envelopes(y, cyc, 1000.0, bandwidth_hz=5.0)
    assert np.abs(m @ got.T.reshape(-1) - rhs).max() < 1e-8 * np.abs(rhs).max()
    assert np.abs(got - ref).max() < 1e-7 * np.abs(ref).max()


@pytest.mark.parametrize("p", [1, 2, 3])
def test_bandwidth_is_minus_3_db_at_half_width(p: int) -> None:
    """A steady tone B/2 off the carrier comes out at 1/sqrt(2) (the weighting's definition)."""
    t = np.arange(20_000) / 1000.0
    env = vold_kalman_envelopes(np.cos(2 * np.pi * 101.0 * t), (100.0 * t)[None], 1000.0, bandwidth_hz=2.0,
                                filter_order=p)
    assert 2 * abs(env[0, 10_000]) == pytest.approx(1 / math.sqrt(2), rel=5e-3)


def test_time_constant_stated() -> None:
    # p = 2: tau = 1 / (pi B (sqrt2 - 1)^(-1/4) sin(pi/4)) = 0.361 / B
    assert time_constant_s(1.0) == pytest.approx(0.3611, abs=1e-4)
    assert time_constant_s(4.0) == pytest.approx(0.3611 / 4, abs=1e-4)


def test_blocks_give_the_whole_record_solution() -> None:
    """Streaming in blocks with 10 time constants of overlap changes the envelopes by < 1e-4 relative."""
    rng = np.random.default_rng(3)
    t = np.arange(30_000) / 1000.0
    y = np.cos(2 * np.pi * 100 * t) * (1 + t / 20) + rng.normal(size=t.size)
    c = (100.0 * t)[None]
    whole = vold_kalman_envelopes(y, c, 1000.0, bandwidth_hz=2.0, block=1 << 30)
    blocks = vold_kalman_envelopes(y, c, 1000.0, bandwidth_hz=2.0, block=4000)
    assert np.abs(whole - blocks).max() < 1e-4 * np.abs(whole).max()


def test_two_close_orders_in_a_runup_one_ramping() -> None:
    """Orders 20.0 (amplitude 1) and 20.5 (1 -> 3 linearly) of the wheel, 5 -> 15 Hz in 20 s.

    Joint extraction at B = 1 Hz (the orders are 2.5-7.5 Hz apart): p = 2 passes a linear
    envelope exactly, so the error is the noise in the band: sigma 0.05 gives an envelope noise of
    about 2 sigma sqrt(B / fs) ~ 0.2 % rms, well inside the 2 % asked outside the first/last second.
    """
    sp = _linear(5.0, 15.0)
    t = _t()
    th = sp.wheel_revs_at(t)
    ramp = 1 + 2 * t / T
    rng = np.random.default_rng(1)
    y = np.cos(2 * np.pi * 20 * th + 0.3) + ramp * np.cos(2 * np.pi * 20.5 * th + 1.0) + 0.05 * rng.normal(size=t.size)
    e = extract_orders(Channel("GB_Z", y, FS, "m/s^2", "acceleration"), sp, [20.0, 20.5], bandwidth_hz=1.0)
    c1, c2 = e.components
    inner = (c1.time_s > 1.0) & (c1.time_s < T - 1.0)
    assert np.abs(c1.amplitude[inner] - 1.0).max() < 0.02
    assert np.abs(c2.amplitude[inner] / (1 + 2 * c2.time_s[inner] / T) - 1.0).max() < 0.02
    assert c1.order == 20.0 and c2.order == 20.5 and e.unit == "m/s^2"
    assert e.time_constant_s == pytest.approx(time_constant_s(1.0))
    # phases come back (cosine reference): 0.3 rad and 1.0 rad
    assert np.median(c1.phase_deg[inner]) == pytest.approx(np.degrees(0.3), abs=1.0)


def test_order_crossing_a_fixed_line_of_the_same_level() -> None:
    """Order 20 sweeps 40 -> 160 Hz through a fixed 100 Hz line of the same amplitude (at t = 10 s).

    Solved jointly (fixed_hz=[100]) the order's envelope stays within 3 % through the crossing;
    extracted alone, the line beats into it by up to 100 %.
    """
    sp = _linear(2.0, 8.0)
    t = _t()
    th = sp.wheel_revs_at(t)
    rng = np.random.default_rng(2)
    y = np.cos(2 * np.pi * 20 * th) + np.cos(2 * np.pi * 100 * t + 0.7) + 0.05 * rng.normal(size=t.size)
    x = Channel("GB_Z", y, FS, "m/s^2", "acceleration")
    e = extract_orders(x, sp, [20.0], bandwidth_hz=1.0, fixed_hz=[100.0])
    order, line = e.components
    near = np.abs(order.time_s - 10.0) < 0.5
    assert np.abs(order.amplitude[near] - 1.0).max() < 0.03
    assert np.abs(line.amplitude[near] - 1.0).max() < 0.03
    assert line.order is None and line.frequency_hz == 100.0
    alone = extract_orders(x, sp, [20.0], bandwidth_hz=1.0).components[0]
    assert np.abs(alone.amplitude[near] - 1.0).max() > 0.2


def test_remove_orders_leaves_the_rest() -> None:
    """Subtracting the extracted order leaves the broadband part: residual RMS within 3 % of the noise's."""
    sp = _linear(5.0, 15.0)
    t = _t()
    th = sp.wheel_revs_at(t)
    noise = 0.3 * np.random.default_rng(4).normal(size=t.size)
    x = Channel("GB_Z", 2 * np.cos(2 * np.pi * 20 * th) + noise, FS, "m/s^2", "acceleration")
    res = remove_orders(x, sp, [20.0], bandwidth_hz=1.0)
    inner = slice(int(FS), int((T - 1) * FS))
    assert np.std(res.values[inner]) == pytest.approx(np.std(noise[inner]), rel=0.03)
    assert res.name == "GB_Z" and res.unit == "m/s^2"



@pytest.mark.parametrize("orders", [[20.0], [20.0, 20.5, 41.0]])
def test_channels_recorded_together_share_one_factorisation(orders: list[float]) -> None:
    """Several channels at once give each channel's own residual (to rounding), one order or several jointly."""
    sp = _linear(5.0, 15.0)
    t = _t()
    th = sp.wheel_revs_at(t)
    rng = np.random.default_rng(9)
    chans = [Channel(f"C{k}", (k + 1) * np.cos(2 * np.pi * 20 * th + k) + 0.5 * np.cos(2 * np.pi * 41 * th)
                     + 0.3 * rng.normal(size=t.size), FS, "m/s^2", "acceleration") for k in range(3)]
    together = remove_orders(chans, sp, orders, bandwidth_hz=1.0, block=3000)
    assert [c.name for c in together] == ["C0", "C1", "C2"]
    for c, r in zip(chans, together, strict=True):
        alone = remove_orders(c, sp, orders, bandwidth_hz=1.0, block=3000)
        np.testing.assert_allclose(r.values, alone.values, rtol=0, atol=1e-9 * np.abs(c.values).max())
    short = Channel("S", chans[0].values[:-5], FS, "m/s^2", "acceleration")
    with pytest.raises(ParameterError, match="'S': not on the time base of 'C0'"):
        remove_orders([chans[0], short], sp, orders)

def test_bad_input_names_the_rule() -> None:
    sp = _linear(5.0, 15.0)
    x = Channel("GB_Z", np.zeros(round(T * FS)), FS, "m/s^2", "acceleration")
    with pytest.raises(ParameterError, match=r"channel 'GB_Z': order 80 reaches 1200.0 Hz .* above the Nyquist"):
        extract_orders(x, sp, [80.0])
    with pytest.raises(ParameterError, match=r"shorter than 8 time constants .* bandwidth_hz=0.01"):
        extract_orders(x, sp, [20.0], bandwidth_hz=0.01)
    with pytest.raises(ParameterError, match=r"bandwidth_hz=-1 must be a finite number > 0"):
        extract_orders(x, sp, [20.0], bandwidth_hz=-1)
    with pytest.raises(ParameterError, match=r"filter_order=7 must be an integer 1..4"):
        extract_orders(x, sp, [20.0], filter_order=7)
    with pytest.raises(ParameterError, match=r"order 0.1 falls to 0.50 Hz, below bandwidth_hz=2"):
        extract_orders(x, sp, [0.1])
    with pytest.raises(ParameterError, match=r"fixed_hz=1500.0 must lie in \[bandwidth_hz, fs/2\)"):
        extract_orders(x, sp, [20.0], fixed_hz=[1500.0])
    y = x.values.copy()
    y[100] = np.nan
    with pytest.raises(ParameterError, match=r"channel 'GB_Z': 1 NaN samples; the Vold–Kalman filter needs a gap-free"):
        extract_orders(x.with_values(y), sp, [20.0])


def test_cli_extract_json_and_figure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``vibkit orders --extract 20,20.5``: JSON `extracted` with envelopes of the run's amplitudes."""
    sp = SpeedReference.from_speed_kmh([0.0, 6.0], [100.0, 200.0], wheel_radius_m=0.43)
    t = np.arange(round(6.0 * 2500.0)) / 2500.0
    th = sp.wheel_revs_at(t)
    acc = Channel("GB_Z", 1.0 * np.cos(2 * np.pi * 20 * th) + 0.5 * np.cos(2 * np.pi * 20.5 * th), 2500.0, "m/s^2",
                  "acceleration")
    tc, _ = tacho_channel(sp, pulses_per_rev=90, fs=10_000.0)
    path = tmp_path / "run.mcap"
    store.write(Recording((acc, tc)), path)
    cfg = tmp_path / "m.toml"
    cfg.write_text('[drivetrain]\npinion_teeth = 35\ngear_teeth = 85\nwheel_radius_m = 0.43\n'
                   '[channels]\ntacho = "TACHO"\ntacho_pulses_per_rev = 90\n')
    png = tmp_path / "e.png"
    rc = main(["orders", str(path), "--config", str(cfg), "--channel", "GB_Z", "--extract", "20,20.5",
               "--bandwidth-hz", "2", "--json", "--png", str(png)])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["bandwidth_hz"] == 2.0 and out["time_constant_s"] == pytest.approx(0.3611 / 2, abs=1e-3)
    ex = out["extracted"]
    assert [x["order"] for x in ex] == [20.0, 20.5]
    assert {"order", "reference", "time_s", "amplitude", "phase_deg"} <= set(ex[0])
    t_s = np.array(ex[0]["time_s"])
    inner = (t_s > 1.5) & (t_s < 4.5)
    assert np.median(np.array(ex[0]["amplitude"])[inner]) == pytest.approx(1.0, rel=0.02)
    assert np.median(np.array(ex[1]["amplitude"])[inner]) == pytest.approx(0.5, rel=0.02)
    assert png.stat().st_size > 1000
    rc = main(["orders", str(path), "--config", str(cfg), "--channel", "GB_Z", "--extract", "20,x"])
    assert rc == 2
    assert "--extract: 'x' is not a number" in capsys.readouterr().err


@pytest.mark.parametrize(("k", "p"), [(1, 2), (2, 1), (2, 2), (3, 3)])
def test_compiled_kernel_is_lapack_on_the_same_band(k: int, p: int) -> None:
    """The compiled joint solve (_vold_kalman_kernel) gives LAPACK's banded Cholesky (solveh_banded on
    _band_upper) on a well-conditioned system (a wide band, components 150 Hz apart), to rounding (1e-10)."""
    from scipy.linalg import solveh_banded

    from vibkit.dsp._vold_kalman_kernel import joint_envelopes
    from vibkit.dsp.vold_kalman import _band_upper, _difference_coefficients

    rng = np.random.default_rng(k * 10 + p)
    n = 300
    t = np.arange(n) / 1000.0
    cyc = np.vstack([(60.0 + 150.0 * i) * t + 5.0 * i * t * t for i in range(k)])  # apart by more than B
    y = rng.normal(size=n)
    r2 = weighting(150.0, 1000.0, filter_order=p) ** 2
    rhs = (np.exp(-2j * np.pi * cyc) * y).T.reshape(-1)
    ref = solveh_banded(_band_upper(n, p, r2, cyc), rhs).reshape(n, k).T
    got = joint_envelopes(y, cyc - np.floor(cyc), r2, _difference_coefficients(p))
    assert np.abs(got - ref).max() < 1e-10 * np.abs(ref).max()
