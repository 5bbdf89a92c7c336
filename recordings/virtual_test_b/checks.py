"""Plain and targeted looks at a recording (numpy / scipy only) for the presence and concealment checks.

* :func:`averaged_spectrum` / :func:`prominent_peaks`: what a plain whole-record averaged spectrum
  shows (Welch, Hann, 50 % overlap; peaks ranked by prominence in dB);
* :func:`wheel_angle` and :func:`order_spectrum`: computed order tracking from the axle tacho
  (rising edges at 2.5 V, interpolated; angle-domain resampling; Hann window; peak amplitude);
* :func:`order_track`: the amplitude of one order in blocks of revolutions, with the block's
  frequency of that order.
"""

from __future__ import annotations

import numpy as np
from scipy import signal


def averaged_spectrum(x: np.ndarray, fs: float, *, df: float = 2.5) -> tuple[np.ndarray, np.ndarray]:
    nper = int(2 ** round(np.log2(fs / df)))
    f, p = signal.welch(np.asarray(x, float), fs, window="hann", nperseg=nper, noverlap=nper // 2)
    return f, p


def prominent_peaks(f: np.ndarray, p: np.ndarray, k: int = 5, *, fmin: float = 5.0,
                    min_prominence_db: float = 0.0) -> np.ndarray:
    """Frequencies of the `k` most prominent peaks (prominence of 10 log10 p, in dB, at least
    `min_prominence_db`)."""
    db = 10 * np.log10(p + 1e-30)
    idx, props = signal.find_peaks(np.where(f >= fmin, db, db.min()), prominence=min_prominence_db, distance=3)
    order = np.argsort(props["prominences"])[::-1][:k]
    return f[idx[order]]


def band_level(f: np.ndarray, p: np.ndarray, lo: float, hi: float) -> float:
    sel = (f >= lo) & (f <= hi)
    return float(np.sum(p[sel]))


def wheel_angle(tacho: np.ndarray, fs: float, ppr: int) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) of the rising edges and the wheel angle (rev) at them."""
    v = np.asarray(tacho, float) - 2.5
    i = np.nonzero((v[:-1] < 0) & (v[1:] >= 0))[0]
    t = (i + v[i] / (v[i] - v[i + 1])) / fs
    return t, np.arange(t.size) / ppr


def resample_angle(x: np.ndarray, fs: float, edges_t: np.ndarray, edges_rev: np.ndarray,
                   spr: int) -> tuple[np.ndarray, np.ndarray]:
    """`x` at `spr` samples per wheel revolution between the first and the last edge."""
    revs = np.arange(edges_rev[0], edges_rev[-1], 1.0 / spr)
    t_at = np.interp(revs, edges_rev, edges_t)
    t = np.arange(len(x)) / fs
    return revs, np.interp(t_at, t, np.asarray(x, float))


def order_spectrum(x: np.ndarray, fs: float, tacho: np.ndarray, ppr: int, *, spr: int = 1024,
                   t0: float = 0.0, t1: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Wheel-order amplitude spectrum (peak, Hann) of `x` between `t0` and `t1` (s)."""
    et, er = wheel_angle(tacho, fs, ppr)
    sel = (et >= t0) & (et <= (t1 if t1 is not None else et[-1]))
    et, er = et[sel], er[sel]
    _, y = resample_angle(x, fs, et, er, spr)
    n_rev = int(len(y) // spr)
    y = y[: n_rev * spr]
    w = np.hanning(len(y))
    a = np.abs(np.fft.rfft((y - y.mean()) * w)) * 2.0 / w.sum()
    return np.fft.rfftfreq(len(y), 1.0 / spr), a


def order_amplitude(orders: np.ndarray, amp: np.ndarray, order: float, half_width: float = 0.02) -> float:
    sel = np.abs(orders - order) <= half_width
    return float(np.max(amp[sel]))


def order_track(x: np.ndarray, fs: float, tacho: np.ndarray, ppr: int, order: float, *,
                block_revs: int = 8, spr: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """(frequency of `order` in Hz, its peak amplitude) per block of `block_revs` revolutions."""
    et, er = wheel_angle(tacho, fs, ppr)
    revs, y = resample_angle(x, fs, et, er, spr)
    t_rev = np.interp(revs, er, et)
    n_blk = len(y) // (block_revs * spr)
    w = np.hanning(block_revs * spr)
    k = round(order * block_revs)
    freq, amp = [], []
    for b in range(n_blk):
        s = slice(b * block_revs * spr, (b + 1) * block_revs * spr)
        seg = y[s]
        spec = np.abs(np.fft.rfft((seg - seg.mean()) * w)) * 2.0 / w.sum()
        amp.append(spec[max(k - 1, 0): k + 2].max())
        dur = t_rev[s][-1] - t_rev[s][0]
        freq.append(order * block_revs / dur)
    return np.array(freq), np.array(amp)


# ------------------------------------------------------------------------------------------------
# presence (targeted look, against the counterfactual) and concealment (plain look)
# ------------------------------------------------------------------------------------------------
def _db(a: float, b: float) -> float:
    return float(20 * np.log10((a + 1e-30) / (b + 1e-30)))


def effect_orders(case) -> list[float]:
    """Wheel orders of the lines the left-out effect makes (empty for broadband effects)."""
    g, k, p = case.spec.gear, case.key, case.physics
    if p == "wheel_polygonization":
        return [float(o) for o in k["orders"]]
    if p == "gear_eccentricity":
        step = 1.0 if k["shaft"] == "gear" else g.ratio
        return [g.gear_teeth - step, g.gear_teeth + step]
    if p == "mesh_harmonics":
        return [float(k["harmonic"] * g.gear_teeth)]
    if p == "motor_torque_ripple":
        return [k["harmonic"] * g.pole_pairs * g.ratio / (1.0 - g.slip)]
    if p == "contact_loss":
        return [2.0 * k["polygon_order"], 3.0 * k["polygon_order"]]
    return []


def resonance_from_mesh_track(sig, spec, lo: float, hi: float) -> float:
    """Frequency (Hz) where the mesh-order amplitude peaks while the mesh sweeps lo..hi (largest channel)."""
    best, f_best = -1.0, float("nan")
    for _name, x in sig.accel.items():
        f, a = order_track(x, spec.fs, sig.tacho, spec.tacho[1], float(spec.gear.gear_teeth), block_revs=4)
        sel = (f >= lo) & (f <= hi)
        if not np.any(sel):
            continue
        fs_, as_ = f[sel], a[sel]
        # smooth over 3 blocks, then a parabola through the top
        sm = np.convolve(as_, np.ones(3) / 3, mode="same")
        i = int(np.argmax(sm))
        if sm[i] > best:
            best, f_best = float(sm[i]), float(fs_[i])
    return f_best


def presence_db(case, on, off) -> float:
    """How far (dB) the targeted look at the effect stands above the counterfactual; the smallest
    over the effect's lines, the largest over channels (and runs)."""
    p = case.physics
    gains = []
    for (_, spec, s1), (_, _, s0) in zip(on, off, strict=False):
        orders = effect_orders(case)
        if orders:
            per_order = []
            for o in orders:
                best = -np.inf
                for name in s1.accel:
                    oa, a1 = order_spectrum(s1.accel[name], spec.fs, s1.tacho, spec.tacho[1])
                    _, a0 = order_spectrum(s0.accel[name], spec.fs, s0.tacho, spec.tacho[1])
                    best = max(best, _db(order_amplitude(oa, a1, o), order_amplitude(oa, a0, o)))
                per_order.append(best)
            # an eccentricity's AM and PM add on one side of the mesh line and cancel on the other
            # (a contact loss: its strongest harmonic, 2N; the higher ones may sink in the broadband)
            gains.append(max(per_order) if p in ("gear_eccentricity", "contact_loss") else min(per_order))
        elif p == "structural_mode":
            fm = case.key["freq_hz"]
            best = -np.inf
            for name in s1.accel:
                f, p1 = averaged_spectrum(s1.accel[name], spec.fs)
                _, p0 = averaged_spectrum(s0.accel[name], spec.fs)
                band = 10 * np.log10(band_level(f, p1, 0.97 * fm, 1.03 * fm) / band_level(f, p0, 0.97 * fm, 1.03 * fm))
                best = max(best, band)
                if spec.tacho:
                    fz, a1 = order_track(s1.accel[name], spec.fs, s1.tacho, spec.tacho[1], spec.gear.gear_teeth)
                    _, a0 = order_track(s0.accel[name], spec.fs, s0.tacho, spec.tacho[1], spec.gear.gear_teeth)
                    sel = np.abs(fz - fm) <= 0.02 * fm
                    if np.any(sel):
                        best = max(best, float(np.max(20 * np.log10(a1[sel] / a0[sel]))))
            gains.append(best)
        elif p == "wheelset_flexibility":
            best = -np.inf
            for m in spec.modes:
                if m.kind != "wheelset":
                    continue
                for name in s1.accel:
                    f, p1 = averaged_spectrum(s1.accel[name], spec.fs)
                    _, p0 = averaged_spectrum(s0.accel[name], spec.fs)
                    lo, hi = 0.96 * m.freq_hz, 1.04 * m.freq_hz
                    best = max(best, 10 * np.log10(band_level(f, p1, lo, hi) / band_level(f, p0, lo, hi)))
            gains.append(best)
        else:
            raise ValueError(f"no presence look for {p!r}")
    return float(max(gains))


def new_prominent_peaks(case, on, off, *, k: int = 6, min_prominence_db: float = 6.0) -> list[tuple[str, str, float]]:
    """(file, channel, Hz) of the `k` most prominent peaks (prominence >= `min_prominence_db`) of each
    plain averaged spectrum that the counterfactual's 2k most prominent peaks do not have (within
    1.5 % or 3 bins)."""
    out = []
    for (fname, spec, s1), (_, _, s0) in zip(on, off, strict=False):
        for name in s1.accel:
            f, p1 = averaged_spectrum(s1.accel[name], spec.fs)
            _, p0 = averaged_spectrum(s0.accel[name], spec.fs)
            pk1 = prominent_peaks(f, p1, k, min_prominence_db=min_prominence_db)
            pk0 = prominent_peaks(f, p0, 2 * k)
            for x in pk1:
                i = int(np.argmin(np.abs(f - x)))
                raised = 10 * np.log10(p1[i] / p0[i]) >= 3.0  # the effect made (or raised) it
                if raised and np.min(np.abs(pk0 - x)) > max(3 * (f[1] - f[0]), 0.015 * x):
                    out.append((fname, name, float(x)))
    return out


def signals_from_recording(rec, spec):
    """The response and tacho samples of a loaded recording, in the form the checks take."""
    from types import SimpleNamespace

    accel = {s.name: rec.channel(s.name).values for s in spec.sensors}
    tacho = rec.channel(spec.tacho[0]).values if spec.tacho else None
    return SimpleNamespace(accel=accel, tacho=tacho)
