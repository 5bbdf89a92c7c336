"""compare and locate on the analytic toy model: self-comparison is clean, an injected effect is located."""

from __future__ import annotations

import numpy as np
import pytest
from compare_toy import speed_of_rec, toy_recording, toy_simulate

from vibkit.compare import compare, components_frame, locate
from vibkit.config import ChannelMap, ModeSpec
from vibkit.errors import ParameterError


def _cmp(rec, cfg, **kw):
    return compare(rec, cfg, simulator=toy_simulate, speed=speed_of_rec(rec, cfg), **kw)


def test_recording_compared_with_itself_has_zero_mismatch(base_config) -> None:
    rec = toy_recording(base_config, fs=10_000.0)
    c = compare(rec, base_config, simulation=rec, speed=speed_of_rec(rec, base_config))
    assert c.misfit == 0.0
    for ch in c.channels:
        assert ch.gain == pytest.approx(1.0, abs=1e-12)
        assert not ch.excess_f.any() and not ch.deficit_f.any() and not ch.excess_o.any() and not ch.deficit_o.any()
    assert locate(c) == ()


def test_model_with_itself_but_another_noise_seed_gives_no_component(base_config) -> None:
    rec = toy_recording(base_config, fs=10_000.0, seed=7)
    c = _cmp(rec, base_config)
    assert locate(c) == ()
    # the significance rule is family-wise: at alpha = 1 % hardly any single cell is flagged by chance
    for ch in c.channels:
        assert ch.excess_f.mean() < 0.002 and ch.deficit_f.mean() < 0.002


def test_unknown_sensor_gain_is_estimated_per_channel(base_config) -> None:
    rec = toy_recording(base_config, fs=10_000.0, gain=2.0)
    c = _cmp(rec, base_config)
    # the x2 sensitivity is absorbed by the model correction; its broadband median also carries the sensor
    # noise the measurement has and the model lacks (a few per cent of the band), hence 10 %
    for ch in c.channels:
        assert ch.gain == pytest.approx(2.0, rel=0.1)
    assert locate(c) == ()


def test_injected_polygon_is_located_at_its_order(base_config) -> None:
    truth = base_config.with_excitations(polygon_orders=(12, 20), polygon_amplitudes_mm=(0.01, 0.015))
    rec = toy_recording(truth, fs=10_000.0)
    comps = locate(_cmp(rec, base_config))
    assert comps, "the 20th order must be located"
    top = comps[0]
    assert (top.kind, top.sign) == ("order", "excess")
    assert top.order == pytest.approx(20.0, abs=0.05)  # pooled-Z centroid on a 0.05-order grid
    assert top.z_other < top.z  # not concentrated at a fixed frequency
    assert set(top.channels) == {"GB_Z", "GB_Y", "AB_Z"}
    assert len(components_frame(comps)) == len(comps)


def test_injected_mode_is_located_at_a_fixed_frequency(base_config) -> None:
    truth = base_config.replace(modes=(*base_config.modes, ModeSpec("x", 733.0, 0.015)))
    rec = toy_recording(truth, fs=10_000.0)
    top = locate(_cmp(rec, base_config))[0]
    assert top.kind == "frequency"
    assert top.frequency_hz == pytest.approx(733.0, abs=5.0)  # within one 4.9 Hz bin


def test_missing_response_channel_is_a_one_line_error(base_config) -> None:
    rec = toy_recording(base_config, duration_s=4.0)
    cfg = base_config.replace(channels=ChannelMap(speed="SPEED", response=("GB_Z", "GB_X")))
    with pytest.raises(ParameterError, match=r"toy\.mcap: \[channels\] response names channel 'GB_X', which the recording lacks"):
        compare(rec, cfg, simulator=toy_simulate)


def test_recording_too_short_for_the_resolution_is_an_error(base_config) -> None:
    rec = toy_recording(base_config, duration_s=0.5, fs=5000.0)
    with pytest.raises(ParameterError, match=r"channel 'GB_Z' lasts 0\.50 s, too short for frame_s=0\.2 s"):
        compare(rec, base_config, simulator=toy_simulate)


@pytest.mark.parametrize(("kw", "msg"), [({"alpha": 0.7}, r"alpha=0\.7 must be in \(0, 0\.5\)"),
                                         ({"frame_s": 0.0}, r"frame_s=0\.0 and speed_bin_kmh=10\.0 must be > 0"),
                                         ({"revs_per_frame": 1}, r"revs_per_frame=1 must be an integer >= 2"),
                                         ({"min_frames": 1}, r"min_frames=1 must be >= 2")])
def test_bad_options_are_named(base_config, kw, msg) -> None:
    rec = toy_recording(base_config, duration_s=4.0)
    with pytest.raises(ParameterError, match=msg):
        compare(rec, base_config, simulator=toy_simulate, **kw)


def test_comparison_maps_have_documented_shapes(base_config) -> None:
    rec = toy_recording(base_config, fs=10_000.0, duration_s=8.0)
    c = _cmp(rec, base_config)
    ch = c.channel("GB_Z")
    nb = ch.speed_kmh.size
    assert ch.speed_edges_kmh.size == nb + 1
    assert ch.measured_f.shape == ch.model_f.shape == ch.floor_f.shape == (nb, ch.frequency_hz.size)
    assert ch.measured_o.shape == (nb, ch.orders.size)
    v, m, s = ch.order_cut(12.0)
    assert v.shape == m.shape == s.shape == (nb,)
    # the 12th-order polygon is in both: its order cut agrees within the cell scatter (about 3 dB)
    ok = np.isfinite(m) & np.isfinite(s)
    assert np.all(np.abs(20 * np.log10(m[ok] / s[ok])) < 4.0)
    assert list(c.to_frame()["channel"]) == ["GB_Z", "GB_Y", "AB_Z"]
    with pytest.raises(ParameterError, match="comparison has no channel 'XX'"):
        c.channel("XX")


def test_recompare_is_compare_with_the_measured_maps_reused(base_config) -> None:
    """recompare (another simulation, same recording, speed and options) gives what compare gives."""
    from vibkit.compare.overlay import recompare

    rec = toy_recording(base_config.with_excitations(polygon_orders=(12,)), fs=10_000.0)
    first = _cmp(rec, base_config, frame_s=0.1)
    other = base_config.with_excitations(mesh_amplitudes=(2.0,) * len(base_config.excitations.mesh_harmonics))
    sim = toy_simulate(other, rec)
    again = recompare(first, sim, config=other)
    fresh = compare(rec, other, simulation=sim, speed=first.speed, frame_s=0.1)
    assert again.misfit == pytest.approx(fresh.misfit, rel=1e-12)
    for a, f, c0 in zip(again.channels, fresh.channels, first.channels, strict=True):
        assert a.basis is c0.basis  # the measurement was not framed again
        np.testing.assert_array_equal(a.model_f, f.model_f)
        np.testing.assert_array_equal(a.excess_o, f.excess_o)
    assert again.params == fresh.params


def test_combination_gives_the_psd_of_the_sum(base_config) -> None:
    """The cross-spectra of two signals give every speed bin's PSD of any combination of them."""
    from vibkit.compare.overlay import combination, recompare

    rec = toy_recording(base_config, fs=10_000.0)
    first = _cmp(rec, base_config)
    a = first.simulation["GB_Z"].values
    b = np.random.default_rng(3).normal(0.0, 0.3, a.size)
    direct = recompare(first, first.simulation.with_channels([first.simulation["GB_Z"].with_values(a - 0.7 * b)]),
                       channels=("GB_Z",)).channels[0]
    via = combination(first, "GB_Z", [a, b])([1.0, -0.7])
    np.testing.assert_allclose(via.model_f, direct.model_f, rtol=1e-4, equal_nan=True)
    np.testing.assert_allclose(via.model_o, direct.model_o, rtol=1e-4, equal_nan=True)
    assert via.misfit == pytest.approx(direct.misfit, rel=1e-3, abs=1e-3)
    assert via.gain == pytest.approx(direct.gain, rel=1e-4)


@pytest.mark.slow
def test_three_hour_run_up_against_a_model_at_half_the_level(base_config) -> None:
    """compare on a 3 h run-up (100 -> 320 km/h, issue 15 item 5): a model that is the measurement at exactly half
    the amplitude must give gain 2 on every channel (6.02 dB in power, every cell alike), no misfit and nothing
    located, whatever the record's length does to the speed bins, the frames and the order maps.

    At 1024 Hz with the 405 Hz mode only (the mesh aliases, which a scaled copy does not mind): the 3 h record in 2 x 11 M samples, a
    minute and about 2.5 GB on one core."""
    from vibkit.compare.structure import locate_structure
    from vibkit.recording import Recording

    cfg = base_config.replace(channels=ChannelMap(speed="SPEED", response=("GB_Z", "GB_Y")), modes=base_config.modes[:1])
    rec = toy_recording(cfg, duration_s=3 * 3600.0, fs=1024.0, v0=100.0, v1=320.0)
    half = Recording(tuple(c.with_values(0.5 * c.values.astype(np.float64)) for c in rec.channels if c.name != "SPEED"),
                     {})
    c = compare(rec, cfg, simulation=half, speed=speed_of_rec(rec, cfg))
    assert [ch.gain for ch in c.channels] == pytest.approx([2.0, 2.0], rel=1e-9)
    assert c.misfit == pytest.approx(0.0, abs=1e-9)
    sp = c.channels[0].speed_kmh
    assert sp.min() < 110.0 and sp.max() > 310.0 and sp.size == 22  # the whole run binned (10 km/h, 24 at most)
    assert len(locate(c)) == 0 and len(locate_structure([c], cfg)[0]) == 0
