"""Figures of vibkit.report.compare: each returns labelled Axes, creates a figure when ax is None."""

from __future__ import annotations

import matplotlib.pyplot as plt
import pytest
from compare_toy import speed_of_rec, toy_recording, toy_simulate

from vibkit.compare import compare, diagnose
from vibkit.config import ModeSpec
from vibkit.report import compare as figs


@pytest.fixture(scope="module")
def mode_result(base_config):
    truth = base_config.replace(modes=(*base_config.modes, ModeSpec("x", 733.0, 0.015)))
    rec = toy_recording(truth, fs=10_000.0, duration_s=10.0)
    return diagnose(rec, base_config, simulator=toy_simulate, speeds=[speed_of_rec(rec, base_config)])


def test_residual_maps_and_overlays_are_labelled(mode_result) -> None:
    cmp = mode_result.before[0]
    for kind, ylabel in (("frequency", "frequency (Hz)"), ("order", "wheel order")):
        ax = figs.plot_residual_map(cmp, channel="GB_Z", kind=kind)
        assert ax.get_xlabel() == "speed (km/h)" and ax.get_ylabel() == ylabel
        plt.close(ax.figure)
    ax = figs.plot_overlay_spectrum(cmp)
    assert "PSD" in ax.get_ylabel() and len(ax.get_lines()) >= 2
    plt.close(ax.figure)
    ax = figs.plot_order_cut(cmp, 12.0)
    assert ax.get_xlabel() == "speed (km/h)"
    plt.close(ax.figure)
    ax = figs.plot_time_traces(cmp, span_s=0.05)
    assert ax.get_xlabel() == "time (s)"
    plt.close(ax.figure)


def test_before_after_draws_measured_before_and_after(mode_result) -> None:
    assert mode_result.findings[0].physics == "structural_mode"
    fig, ax = plt.subplots()
    assert figs.plot_before_after(mode_result, ax=ax) is ax
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert labels[0] == "measured" and labels[1].startswith("model before") and labels[2].startswith("model after")
    plt.close(fig)


def test_before_after_without_finding(base_config) -> None:
    rec = toy_recording(base_config, fs=5000.0, duration_s=6.0)
    res = diagnose(rec, base_config, simulator=toy_simulate, speeds=[speed_of_rec(rec, base_config)])
    ax = figs.plot_before_after(res)
    assert "no finding" in ax.get_title()
    plt.close(ax.figure)
    _ = compare


def test_structure_figure_marks_what_the_model_lacks(mode_result) -> None:
    from vibkit.compare.structure import structure_features

    cmp = mode_result.before[0]
    feats = structure_features(cmp)
    assert any(not f.explained_by for f in feats)  # the 733 Hz mode the model lacks
    for kind, xlabel in (("order", "wheel order"), ("frequency", "frequency (Hz)")):
        ax = figs.plot_structure(cmp, feats, kind=kind)
        assert ax.get_xlabel() == xlabel and "dB" in ax.get_ylabel()
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert "measured" in labels
        if kind == "frequency":
            assert "the model lacks it" in labels
        plt.close(ax.figure)
