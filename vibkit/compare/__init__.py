"""Model versus recording: overlay, mismatch maps, diagnosis (pure computation on Recordings).

- :func:`compare` drives the model with a recording's own speed and torque and builds, per response
  channel, speed x frequency and speed x order maps of both with the significance of every cell;
- :func:`calibrate_transfer` calibrates the model's rail transfer paths on a reference run
  (``[[transfer]]`` curves) so that what differs from that run stands out;
- :func:`locate_structure` finds the lines and resonances the measurement has and the model lacks
  (structure before level: these are the components the diagnosis names);
- :func:`locate` turns significant level residual into ridges and humps (reported as unexplained,
  not named: a model's transfer paths are off by 5-20 dB);
- :func:`candidates_for` names a component with a physics term of the vocabulary and its evidence;
- :func:`diagnose` adds the best-supported term by one acceptance rule (vibkit.compare.acceptance),
  refits, looks again (greedy) and reports the misfit before and after with the improved config.
"""

from .diagnose import DiagnosisResult, Finding, check_recordings, diagnose
from .fit import FitResult, apply_term, fit_mode_shape
from .mismatch import MismatchComponent, components_frame, locate
from .naming import PHYSICS, Candidate, candidates_for, order_scale
from .overlay import ChannelComparison, Comparison, compare, response_channels, simulate_like
from .structure import Feature, locate_structure, structure_features
from .transfer import calibrate_transfer, estimate_transfer, with_reference

__all__ = [
    "PHYSICS",
    "Candidate",
    "ChannelComparison",
    "Comparison",
    "DiagnosisResult",
    "Feature",
    "Finding",
    "FitResult",
    "MismatchComponent",
    "apply_term",
    "calibrate_transfer",
    "candidates_for",
    "check_recordings",
    "compare",
    "components_frame",
    "diagnose",
    "estimate_transfer",
    "fit_mode_shape",
    "locate",
    "locate_structure",
    "order_scale",
    "response_channels",
    "simulate_like",
    "structure_features",
    "with_reference",
]
