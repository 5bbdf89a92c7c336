"""Mesh sidebands at even multiples of the wheel rate name the wheelset's bending turning with the wheel.

The built-in model with ``[model] wheelset_frame = "rotating"`` makes them (docs/model.md); a gear eccentricity
modulates once per revolution and makes +-1 first (docs/diagnose.md section 4).
"""

from __future__ import annotations

import math

import pytest

from vibkit.compare.mismatch import MismatchComponent
from vibkit.compare.naming import _even_wheel_sidebands


def _line(order: float) -> MismatchComponent:
    return MismatchComponent(kind="order", sign="excess", order=order, frequency_hz=order * 30.0, z=8.0, z_other=math.nan,
                             excess_db=10.0, peak_db=10.0, speed_kmh=(250.0, 290.0), n_bins=4, n_observed=4,
                             model_above_floor_db=0.0, channels=("GB_Z",), source="test")


def test_even_only_family_is_recognised_with_its_members() -> None:
    ctx = [_line(87.0), _line(83.0), _line(89.0), _line(81.0), _line(91.0)]
    hit = _even_wheel_sidebands(87.0, 0.13, 85, ctx, 1.0)
    assert hit is not None
    _, h, k, family = hit
    assert (h, k) == (1, 2) and family == [-2, 2, -4, 4, 6]


@pytest.mark.parametrize("odd", [86.0, 84.0, 88.0])
def test_an_odd_sideband_makes_it_a_once_per_revolution_family(odd: float) -> None:
    # +-1 or +-3 beside +-2: the eccentricity's family, not the twice-per-revolution modulation
    assert _even_wheel_sidebands(87.0, 0.13, 85, [_line(87.0), _line(83.0), _line(odd)], 1.0) is None


def test_not_a_sideband_or_beyond_the_family_is_no_hit() -> None:
    assert _even_wheel_sidebands(85.0, 0.13, 85, [], 1.0) is None  # the mesh harmonic itself
    assert _even_wheel_sidebands(95.0, 0.13, 85, [], 1.0) is None  # +10: beyond +-6
    assert _even_wheel_sidebands(87.5, 0.13, 85, [], 1.0) is None  # not an integer sideband
    # second harmonic (170) - 4, with the order scale of a radius error applied to the context as to the line
    hit = _even_wheel_sidebands(166.0, 0.13, 85, [_line(166.0 * 1.004)], 1.004)
    assert hit is not None and hit[1:3] == (2, -4)


def test_the_built_in_model_with_its_wheelset_turning_is_diagnosed_from_a_rigid_config() -> None:
    # the test article: the model's flexible wheelset with its bending modes in the rotating frame; the analyst's
    # config takes the wheelset as rigid. What tells them apart is the even-sideband family of the mesh.
    from vibkit.compare import diagnose
    from vibkit.config import ChannelMap, Excitations, ModelConfig, ModeSpec
    from vibkit.model import OperatingProfile, simulate

    cfg = ModelConfig(channels=ChannelMap(speed="SPEED", response=("GB_Z", "GB_Y", "AB_Z")),
                      modes=(ModeSpec("housing-1", 405.0, 0.02), ModeSpec("housing-2", 578.0, 0.02)),
                      excitations=Excitations(mesh_harmonics=(1, 2), rail_irregularity=True))
    truth = cfg.with_structure(wheelset_flexible=True).replace(model={"wheelset_frame": "rotating"})
    prof = OperatingProfile.synthetic(duration_s=10.0, kind="run-up", v_start_kmh=180.0, v_max_kmh=220.0)
    meas = simulate(truth, prof, fs_out=5120.0, seed=11)
    res = diagnose(meas, cfg, max_terms=1)
    assert res.findings, "nothing found"
    first = res.findings[0]
    assert first.physics == "wheelset_flexibility", first.evidence
    assert first.parameters["wheelset_frame"] == "rotating"
    family = first.parameters["sidebands"]
    assert family and not any(k % 2 for k in family), family
