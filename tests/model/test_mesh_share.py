"""A mode whose frequency follows the torque-dependent mesh stiffness ([[modes]] mesh_share).

Analytic truth: f(T) = f_ref sqrt(1 + s (k(T)/k(T_ref) - 1)) with the seed-003 mesh stiffness
(909.28 / 1108.22 / 1242.83 kN/mm at 500 / 1000 / 1500 N*m, T_ref 1000 N*m); the assembled model
must have its mode there, and the fit must give back f_ref and s from the two frequencies.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vibkit.compare.fit import mesh_share_fit
from vibkit.config import ConfigError, ModeSpec, dumps_config, load_config, parse_config
from vibkit.model import OperatingProfile, build_model
from vibkit.model.simulate import modes_at_torque

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover (Python 3.10)
    import tomli as tomllib

K = {500.0: 909.28 / 1108.22, 1000.0: 1.0, 1500.0: 1242.83 / 1108.22}


def _config(share: float, tds: bool = True):
    cfg = load_config()
    modes = (*cfg.modes, ModeSpec("mesh-coupled", 1841.0, 0.025, mesh_share=share))
    return cfg.replace(modes=modes).with_structure(torque_dependent_stiffness=tds)


def _profile(torque: float) -> OperatingProfile:
    return OperatingProfile.synthetic(duration_s=1.0, kind="constant", v_max_kmh=200.0, torque_nm=torque)


@pytest.mark.parametrize("torque", [500.0, 1000.0, 1500.0])
def test_the_mode_sits_at_the_stiffness_of_the_runs_torque(torque) -> None:
    s = 0.2
    cfg = modes_at_torque(_config(s), _profile(torque))
    want = 1841.0 * math.sqrt(1 + s * (K[torque] - 1))
    got = next(m for m in cfg.modes if m.name == "mesh-coupled").freq_hz
    assert got == pytest.approx(want, rel=1e-9)
    # the assembled drivetrain has its mode there (the housing modes are tuned in situ)
    f = build_model(cfg).natural_frequencies_hz()
    assert np.min(np.abs(f - want)) / want < 1e-3


def test_without_the_switch_or_the_share_nothing_moves() -> None:
    for cfg in (_config(0.2, tds=False), _config(0.0)):
        assert modes_at_torque(cfg, _profile(500.0)) is cfg


def test_mesh_share_round_trips_and_bad_values_name_the_mode() -> None:
    cfg = _config(0.23)
    again = parse_config(tomllib.loads(dumps_config(cfg)))
    assert next(m for m in again.modes if m.name == "mesh-coupled").mesh_share == 0.23
    assert "mesh_share" not in dumps_config(load_config())  # the default is not written
    with pytest.raises(ConfigError, match=r"'mesh-coupled'.*mesh_share"):
        ModeSpec("mesh-coupled", 1841.0, mesh_share=1.5)
    with pytest.raises(ConfigError, match="mesh_share"):
        parse_config({"modes": [{"name": "m", "freq_hz": 900.0, "mesh_share": -0.1}]})


def test_the_fit_gives_back_the_reference_frequency_and_the_share() -> None:
    f_ref, s = 1850.0, 0.2
    runs = [(t, f_ref * math.sqrt(1 + s * (K[t] - 1))) for t in (500.0, 1500.0)]
    cfg = _config(0.0)
    got = mesh_share_fit(cfg, {"mode": "mesh-coupled", "runs": runs})
    assert got == pytest.approx((f_ref, s), rel=1e-6)
    # three torques, one of them off by 1 Hz: least squares, close
    runs3 = [*runs, (1000.0, f_ref + 1.0)]
    f3, s3 = mesh_share_fit(cfg, {"mode": "mesh-coupled", "runs": runs3})
    assert f3 == pytest.approx(f_ref, abs=1.0) and s3 == pytest.approx(s, abs=0.02)
    # a frequency that falls with torque cannot be a stiffening mesh: share 0, the mean frequency
    falling = [(500.0, 1860.0), (1500.0, 1840.0)]
    assert mesh_share_fit(cfg, {"mode": "mesh-coupled", "runs": falling})[1] == 0.0
    assert mesh_share_fit(cfg, {"mode": "mesh-coupled", "runs": runs[:1]}) is None  # one torque
    assert mesh_share_fit(cfg, {"mode": "no-such-mode", "runs": runs}) is None
    assert dataclasses.replace(cfg.modes[-1], mesh_share=s).mesh_share == s
