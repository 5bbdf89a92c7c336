"""What the built-in model gives the terms diagnose adds or refits, read once for every stage.

The naming, the fits, the level refit and the structure stage all need a few of the model's own
numbers: its wheelset bending modes (what ``wheelset_flexible`` would add), the direction factor of a
new housing mode at a sensor, the first mesh harmonic's transmission error, the default polygon depth
and the seed-002 torque-ripple fractions. They live here, below every stage of vibkit.compare, so
that no stage imports another for them.
"""

from __future__ import annotations

from typing import Any

from ..config import ModelConfig
from ..errors import VibkitError
from ..model.components import DEFAULT_POLYGON_MM, SEED002_RIPPLE

__all__ = ["DEFAULT_POLYGON_MM", "SEED002_RIPPLE", "default_participation", "model_te1_um", "model_wheelset_modes",
           "wheelset_mode_hz"]


def model_wheelset_modes(config: ModelConfig) -> tuple[Any, ...]:
    """The model's wheelset bending modes (``vibkit.model.params.WheelsetMode``) with `config`'s parameters.

    Empty when the model's parameters cannot be read (then seed 000's FE frequencies stand in where only
    frequencies are needed).
    """
    try:
        from ..model.params import model_params

        return tuple(model_params(config.with_structure(wheelset_flexible=True)).wheelset_modes or ())
    except (ImportError, AttributeError, KeyError, TypeError, VibkitError):
        return ()


def wheelset_mode_hz(config: ModelConfig) -> tuple[float, ...]:
    """Wheelset bending frequencies the model would add with ``wheelset_flexible`` (seed 000: 338, 381, 591 Hz)."""
    return tuple(float(m.freq_hz) for m in model_wheelset_modes(config)) or (338.0, 381.0, 591.0)


def default_participation(config: ModelConfig, channel: str) -> float:
    """The model's participation of a new housing mode at `channel` (housing z 1.0, y 0.6, x 0.4; others 0)."""
    try:
        from ..model.assembly import sensor_for
        from ..model.params import model_params

        s = sensor_for(channel, model_params(config))
        return {"z": 1.0, "y": 0.6, "x": 0.4}.get(s.direction, 1.0) if s.body == "housing" else 0.0
    except (ImportError, AttributeError, KeyError):
        return 1.0


def model_te1_um(config: ModelConfig) -> float:
    """The model's transmission-error amplitude at the first mesh harmonic (um), 1.0 when unknown."""
    try:
        from ..model.assembly import build_model

        m = build_model(config)
        te = m.params["te_mesh_um"]
        return float(te) if te is not None else 0.5 * float(m.quantities["fi_um"])
    except (ImportError, KeyError, AttributeError, TypeError):
        return 1.0
