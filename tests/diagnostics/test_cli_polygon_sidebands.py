"""`vibkit polygon` and `vibkit sidebands` in-process: JSON keys, config and speed errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vibkit.cli import main
from vibkit.io import store
from vibkit.recording import Channel, Recording
from vibkit.testing import runup_profile

FS = 12_000.0


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("cli")
    sp = runup_profile(150.0, 300.0, 30.0, wheel_radius_m=0.43, shape="linear")
    t = np.arange(sp.t_start, sp.t_end, 1 / FS)
    th = sp.wheel_revs_at(t)
    rng = np.random.default_rng(0)
    ab = 2.0 * np.sin(2 * np.pi * 20 * th) + 1.0 * np.sin(2 * np.pi * 6 * th) + rng.normal(0, 1.0, t.size)
    gb = 2.0 * (1 + 0.3 * np.cos(2 * np.pi * 85 / 35 * th)) * np.cos(2 * np.pi * 85 * th) + rng.normal(0, 0.3, t.size)
    ts = np.arange(0, 30.0, 0.05)
    speed = Channel("SPEED", sp.speed_kmh_at(ts), 20.0, "km/h", "speed")
    chans = (Channel("AB_Z", ab, FS, "m/s^2", "acceleration"), Channel("GB_Y", gb, FS, "m/s^2", "acceleration"))
    rec = d / "run.mcap"
    store.write(Recording((*chans, speed)), rec)
    nospeed = d / "nospeed.mcap"
    store.write(Recording(chans), nospeed)
    good = d / "good.toml"
    good.write_text('[drivetrain]\npinion_teeth = 35\ngear_teeth = 85\nwheel_radius_m = 0.43\n[channels]\nspeed = "SPEED"\n')
    bad = d / "bad.toml"
    bad.write_text('[drivetrain]\npinion_teeth = 35\ngear_teeth = 85\n')
    return {"rec": rec, "nospeed": nospeed, "good": good, "bad": bad}


def test_polygon_json(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["polygon", str(files["rec"]), "--config", str(files["good"]), "--channel", "AB_Z", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert {"orders", "speed_kmh"} <= set(out)
    assert [o["order"] for o in out["orders"]] == list(range(1, 41))
    assert {"order", "amplitude", "level_db_re_1um", "significant"} <= set(out["orders"][0])
    assert [o["order"] for o in out["orders"] if o["significant"]] == [6, 20]
    assert out["orders"][19]["amplitude"] == pytest.approx(2.0, rel=0.05)
    assert out["speed_kmh"]["min"] == pytest.approx(150, abs=3) and out["speed_kmh"]["max"] == pytest.approx(300, abs=3)


def test_polygon_text_and_png(files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "p.png"
    assert main(["polygon", str(files["rec"]), "--channel", "AB_Z", "--png", str(png)]) == 0  # no --config: seed gearbox
    assert png.stat().st_size > 1000
    assert "polygon orders [6, 20]" in capsys.readouterr().out


def test_config_without_wheel_radius(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    """One rule for every verb (issue 18 item 4): a drivetrain key the config lacks takes the seed gearbox's
    value, and the verb says so in one line naming the config and the key."""
    for verb in ("polygon", "sidebands"):
        assert main([verb, str(files["rec"]), "--config", str(files["bad"])]) == 0
        err = capsys.readouterr().err
        assert f"{files['bad']}: [drivetrain] gives no wheel_radius_m" in err and "seed gearbox" in err


def test_no_speed_reference(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    for verb in ("polygon", "sidebands"):
        assert main([verb, str(files["nospeed"])]) == 2
        assert "no speed reference" in capsys.readouterr().err


def test_sidebands_json(files: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["sidebands", str(files["rec"]), "--config", str(files["good"]), "--channel", "GB_Y", "--harmonics", "1",
               "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mesh_order"] == 85
    fam = {(f["harmonic"], f["shaft"]): f for f in out["families"]}
    assert fam[(1, "pinion")]["significant"] and not fam[(1, "wheel")]["significant"]
    sb = {s["k"]: s["amplitude"] for s in fam[(1, "pinion")]["sidebands"]}
    assert sb[1] == pytest.approx(0.3, rel=0.05) and sb[-1] == pytest.approx(0.3, rel=0.05)
