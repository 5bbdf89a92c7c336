"""[[transfer]] corrections of the model's rail path: the FIR, the superposition, the config round trip."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from vibkit.config import (
    ChannelMap,
    ConfigError,
    Excitations,
    ModelConfig,
    ModeSpec,
    TransferSpec,
    dumps_config,
    parse_config,
)
from vibkit.model import OperatingProfile, simulate
from vibkit.model.transfer import _filter, fir_from_curve, rail_only

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

FS = 5120.0


def test_fir_is_zero_phase_and_follows_the_curve() -> None:
    t = np.arange(int(16 * FS)) / FS
    f = np.fft.rfftfreq(1024, 1 / FS)
    g = np.where(np.abs(f - 830.0) <= 40.0, 10.0, 0.0)
    h = fir_from_curve(f, g, FS)
    assert h.size % 2 == 1
    inner = slice(h.size, -h.size)
    for f0, gain_db in ((830.0, 10.0), (400.0, 0.0), (1500.0, 0.0)):
        x = np.sin(2 * np.pi * f0 * t)
        y = _filter(x, h)
        # amplitude and phase at once: the output is the input scaled, with no delay
        assert np.max(np.abs(y[inner] - 10 ** (gain_db / 20) * x[inner])) < 0.01 * 10 ** (gain_db / 20)


def test_fir_of_a_flat_curve_is_the_identity() -> None:
    x = np.random.default_rng(0).standard_normal(20_000)
    y = _filter(x, fir_from_curve([0.0, 1000.0, 2560.0], [0.0, 0.0, 0.0], FS))
    assert np.max(np.abs(y - x)[3000:-3000]) < 1e-9


def _config(**kw) -> ModelConfig:
    return ModelConfig(channels=ChannelMap(speed="SPEED", response=("GB_Z", "AB_Z")),
                       modes=(ModeSpec("housing-1", 578.0, 0.02),),
                       excitations=Excitations(mesh_harmonics=(1,), rail_irregularity=True), **kw)


def _profile() -> OperatingProfile:
    return OperatingProfile.synthetic(duration_s=4.0, kind="constant", v_max_kmh=200.0)


def _psd(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return signal.welch(x, FS, nperseg=1024)


def test_rail_only_keeps_the_rail_and_nothing_else() -> None:
    cfg = _config().with_excitations(polygon_orders=(20,), pinion_orders=(12.0,), torque_ripple_harmonics=(6,))
    r = rail_only(cfg)
    ex = r.excitations
    assert ex.rail_irregularity and not (ex.polygon_orders or ex.mesh_harmonics or ex.pinion_orders
                                         or ex.torque_ripple_harmonics or ex.eccentricity)
    assert [m.name for m in rail_only(cfg.replace(modes=(*cfg.modes, ModeSpec("x", 830.0))), ["housing-1"]).modes] == ["housing-1"]
    assert rail_only(cfg, []).modes == ()  # measured through modes the config no longer has: none kept
    assert rail_only(cfg, None).modes == cfg.modes


def test_superposition_split_is_exact_for_the_linear_contact() -> None:
    """A 0 dB curve must give the model's own output: total - rail + rail (same seed, same rail profile)."""
    cfg = _config()
    f = [0.0, FS / 2]
    flat = cfg.replace(transfer=(TransferSpec("GB_Z", f, [0.0, 0.0]),))
    a = simulate(cfg, _profile(), fs_out=FS)
    b = simulate(flat, _profile(), fs_out=FS)
    x, y = a["GB_Z"].values, b["GB_Z"].values
    assert np.max(np.abs(x - y)) <= 1e-4 * np.max(np.abs(x))
    np.testing.assert_array_equal(a["AB_Z"].values, b["AB_Z"].values)  # not corrected: untouched


def test_curve_scales_the_rail_broadband_but_not_the_mesh_line() -> None:
    cfg = _config()
    f = np.fft.rfftfreq(1024, 1 / FS)
    up = cfg.replace(transfer=(TransferSpec("GB_Z", tuple(f), tuple(np.full(f.size, 6.0))),))
    a = simulate(cfg, _profile(), fs_out=FS)
    b = simulate(up, _profile(), fs_out=FS)
    rail = simulate(rail_only(cfg), _profile(), fs_out=FS)
    ff, pa = _psd(a["GB_Z"].values)
    _, pb = _psd(b["GB_Z"].values)
    _, pr = _psd(rail["GB_Z"].values)
    fw = 200.0 / 3.6 / (2 * np.pi * cfg.drivetrain.wheel_radius_m)
    f_mesh = cfg.drivetrain.gear_teeth * fw
    mesh = int(np.argmin(np.abs(ff - f_mesh)))
    rail_dominated = (pr > 0.9 * pa) & (ff > 50) & (ff < 2000) & (np.abs(ff - f_mesh) > 30)
    assert rail_dominated.sum() > 50
    gain = 10 * np.log10(pb[rail_dominated] / pa[rail_dominated])
    assert np.median(gain) == pytest.approx(6.0, abs=0.3)
    assert 10 * np.log10(pb[mesh] / pa[mesh]) == pytest.approx(0.0, abs=0.5)


def test_transfer_round_trips_through_toml() -> None:
    spec = TransferSpec("GB_Z", (0.0, 5.0, 10.0), (1.5, -2.25, 3.0), reference="control.mcap", modes=("housing-1",))
    cfg = _config(transfer=(spec,))
    back = parse_config(tomllib.loads(dumps_config(cfg)))
    assert back.transfer == (spec,)


@pytest.mark.parametrize("table, match", [
    ({"channel": "GB_Z", "freq_hz": [0.0, 5.0], "gain_db": [1.0]}, "equal length"),
    ({"channel": "GB_Z", "freq_hz": [5.0, 5.0], "gain_db": [1.0, 2.0]}, "strictly increasing"),
    ({"channel": "GB_Z", "freq_hz": [0.0, 5.0], "gain_db": [1.0, "x"]}, "finite number"),
    ({"channel": "GB_Z", "freq_hz": [0.0, 5.0], "gain_db": [1.0, 2.0], "path": "mesh"}, "path='mesh'"),
    ({"channel": "GB_Z", "freq_hz": [0.0, 5.0]}, "missing key 'gain_db'"),
    ({"channel": "GB_Z", "freq_hz": [0.0, 5.0], "gain_db": [1.0, 2.0], "gain": 1}, "unknown key 'gain'"),
])
def test_bad_transfer_tables_are_named(table, match) -> None:
    with pytest.raises(ConfigError, match=match) as err:
        parse_config({"channels": {"response": ["GB_Z"]}, "transfer": [table]}, source="m.toml")
    assert "m.toml" in str(err.value) and "[[transfer]]" in str(err.value)


def test_transfer_of_a_channel_that_is_not_a_response_is_refused() -> None:
    cfg = _config(transfer=(TransferSpec("GB_X", (0.0, 10.0), (0.0, 0.0)),))
    with pytest.raises(ConfigError, match="'GB_X', which is not in \\[channels\\] response"):
        simulate(cfg, _profile(), fs_out=FS)


def test_two_curves_for_one_channel_are_refused() -> None:
    t = {"channel": "GB_Z", "freq_hz": [0.0, 5.0], "gain_db": [1.0, 2.0]}
    with pytest.raises(ConfigError, match="'GB_Z' appears 2 times"):
        parse_config({"channels": {"response": ["GB_Z"]}, "transfer": [t, t]})


def test_contact_driven_mode_is_a_one_way_sdof_of_the_contact_force() -> None:
    """A [[modes]] entry with drive = "contact" adds participation x the modal acceleration of
    m q'' + 2 zeta w m q' + w^2 m q = F_dyn; the drivetrain does not feel it. Closed form: the added
    output over the dynamic contact force is phi (i w)^2 / (m (w_n^2 - w^2 + 2 i zeta w_n w))."""
    from vibkit.model.params import model_params
    from vibkit.model.simulate import run_model

    f_n, zeta, phi = 830.0, 0.05, 0.003
    cfg = _config()
    with_mode = cfg.replace(modes=(*cfg.modes, ModeSpec("c", f_n, zeta, {"GB_Z": phi, "AB_Z": 0.0}, drive="contact")))
    prof = _profile()
    a = run_model(cfg, prof, fs_out=FS, seed=2)
    b = run_model(with_mode, prof, fs_out=FS, seed=2)
    np.testing.assert_array_equal(a.contact_force_n, b.contact_force_n)  # one way: nothing acts back
    np.testing.assert_array_equal(a.channel("AB_Z"), b.channel("AB_Z"))
    fs = a.fs_internal
    f_dyn = a.contact_force_n.astype(np.float64).sum(axis=1)
    f_dyn -= f_dyn.mean()
    dy = b.channel("GB_Z").astype(np.float64) - a.channel("GB_Z").astype(np.float64)
    f, pxy = signal.csd(f_dyn, dy, fs, nperseg=8192)
    _, pxx = signal.welch(f_dyn, fs, nperseg=8192)
    h = pxy / pxx
    m = model_params(cfg)["housing_modal_mass_kg"]
    w, wn = 2 * np.pi * f, 2 * np.pi * f_n
    h0 = phi * (1j * w) ** 2 / (m * (wn**2 - w**2 + 2j * zeta * wn * w))
    band = (f > 0.6 * f_n) & (f < 1.4 * f_n)
    np.testing.assert_allclose(np.abs(h[band]), np.abs(h0[band]), rtol=0.025)  # first-order hold: -1 %
    assert np.max(np.abs(np.angle(h[band] / h0[band]))) < 0.02  # rad
    assert f[band][np.argmax(np.abs(h[band]))] == pytest.approx(f_n * (1 + 2 * zeta**2), rel=0.01)  # accel peak


def test_contact_driven_mode_round_trips_and_bad_drive_is_named() -> None:
    cfg = _config().replace(modes=(ModeSpec("c", 830.0, 0.05, {"GB_Z": 0.01}, drive="contact"),))
    text = dumps_config(cfg)
    assert 'drive = "contact"' in text
    assert parse_config(tomllib.loads(text)).modes == cfg.modes
    assert "drive =" not in dumps_config(_config())  # the default is not written
    with pytest.raises(ConfigError, match="drive='rail' must be 'coupled' or 'contact'"):
        parse_config({"modes": [{"name": "x", "freq_hz": 800.0, "drive": "rail"}]})
