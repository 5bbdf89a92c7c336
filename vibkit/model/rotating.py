"""Wheelset bending modes carried in the wheelset's rotating body frame (``[model] wheelset_frame = "rotating"``).

A flexible-body wheelset (seed 000's Simpack model) keeps its bending modes in its own body frame, which
turns with the wheel angle θ. A mode of shape φ(y) whose plane makes the angle ``a`` (``phase_rad``) with
the vertical at θ = 0 then moves a point of the axle by ``φ(y) q cos(θ + a)`` vertically (and
``φ(y) q sin(θ + a)`` horizontally). Every connection of the wheelset to the track frame (wheel-rail
contacts, axle boxes, gear seat along the line of action, gear bearings) has the row

    J(t) = J0 + Σ_m φ_cm cos(θ + a_m − α_c) e_m ,

J0 its fixed part, α_c the angle of its direction from the vertical (0 for the vertical springs, the line
of action's for the gear seat). Its stiffness k J(t) J(t)ᵀ is the rotation average (held in K0:
``k (J0 J0ᵀ + P_c)`` with ``P_c[m, n] = φ_cm φ_cn cos(a_m − a_n) / 2``) plus a part varying as cos θ (the
cross terms J0 ⊗ e_m) and cos² θ − 1/2 (the modal terms, at 2θ): iterated in the integrator's remainder.

Three further terms follow from the rotating frame:

- **static preload**: the DOFs are displacements about the static equilibrium under gravity of the track
  frame, where the connection forces (wheel loads P0 up at the wheels, the axle-box loads and the gearbox and
  gear weights down) balance gravity. On a rotating mode they do not cancel: its generalised force is
  ``Q_m(t) = cos(θ + a_m) [P0 (φ_wL + φ_wR) − F_ab (φ_bL + φ_bR) − (F_gb + m_g g) φ_gs]`` (the wheelset's own
  weight gives none: its modes are mass-orthogonal to its rigid translation). F_gb is the gearbox's weight
  on the axle, the housing pivoting on the axle and hung on the C-bracket: ``g [m_h (1 − a/(2 L_c)) +
  m_p (1 − a/L_c)]`` with the housing's centre of mass taken half-way to the pinion (a = ``pinion_offset_m``,
  L_c = ``c_bracket_offset_m``); F_ab = ``(2 P0 − g (m_w + m_g) − F_gb) / 2``, the wheelset's vertical balance.
  The mesh force under torque needs no term: it is a force of the model's own DOFs (the gear seat row rotates).
- **spin softening**: ``− m_m Ω² q_m`` (the centrifugal term of a mode in a frame turning at Ω; 0.7 % of the
  first mode's stiffness at 280 km/h).
- **rotating output**: the housing's bore mismatch ``bore_tilt q cos(θ + a)`` (its stress, ``stress_row``).

Left out: the horizontal component of every connection but the gear seat (the model has no longitudinal
DOFs: a mode turned horizontal meets only its own stiffness and the line of action's share), the
kinematic velocity ``φ q dθ/dt sin(θ + a)`` in the connection dampers (c Ω / k ≈ 1e-3), the Coriolis
coupling (one plane per mode has no partner plane) and the horizontal static loads (traction force).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError

__all__ = ["CONNECTIONS", "GRAVITY", "RotatingWheelset", "line_of_action_angle", "static_preload"]

GRAVITY = 9.81
#: the wheelset's connections to the track frame, in the order of the arrays of RotatingWheelset; the
#: first two (the wheel-rail contacts) take the contact law of the integrator, the rest are linear springs
CONNECTIONS = ("contact_l", "contact_r", "axlebox_l", "axlebox_r", "gear_seat", "gear_bearing")


@dataclass(frozen=True, slots=True, eq=False)
class RotatingWheelset:
    """The rotating wheelset modes of an assembled model (DrivetrainModel.rotating).

    Attributes
    ----------
    mode_index : ndarray of int, shape (n_m,)
        DOF index of each mode's coordinate.
    phase_rad, modal_mass_kg, preload_n : ndarray, shape (n_m,)
        The mode's plane at θ = 0, its modal mass and the amplitude Q_m of its static preload (N).
    J0 : ndarray, shape (n_c, n)
        Fixed part of each connection's row (order :data:`CONNECTIONS`).
    phi : ndarray, shape (n_c, n_m)
        Shape of each mode in each connection's row (sign included).
    alpha_rad, stiffness, damping : ndarray, shape (n_c,)
        Direction of each connection from the vertical; its stiffness (N/m; the contacts' linearised
        k_H) and damping (N s/m).
    torque_scaled : ndarray of int, shape (n_c,)
        1 for a connection whose stiffness follows the torque-dependent bearing factor (gear bearings).
    bore_tilt : ndarray, shape (n_m,)
        The housing's bore mismatch per unit modal coordinate (stress output).
    """

    mode_index: NDArray[np.int64]
    phase_rad: NDArray[np.float64]
    modal_mass_kg: NDArray[np.float64]
    preload_n: NDArray[np.float64]
    J0: NDArray[np.float64]
    phi: NDArray[np.float64]
    alpha_rad: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    damping: NDArray[np.float64]
    torque_scaled: NDArray[np.int64]
    bore_tilt: NDArray[np.float64]

    @property
    def n_modes(self) -> int:
        return int(self.mode_index.size)

    def mean_products(self) -> NDArray[np.float64]:
        """P_c[m, n] = φ_cm φ_cn cos(a_m − a_n) / 2, the rotation average of g_cm g_cn; shape (n_c, n_m, n_m)."""
        a = self.phase_rad
        cdiff = np.cos(a[:, None] - a[None, :])
        return 0.5 * self.phi[:, :, None] * self.phi[:, None, :] * cdiff[None]

    def embedded_mean(self, c: int, n: int) -> NDArray[np.float64]:
        """Connection `c`'s P_c placed on the mode block of an n x n matrix."""
        out = np.zeros((n, n))
        i = self.mode_index
        out[np.ix_(i, i)] = self.mean_products()[c]
        return out

    def shape_factors(self, theta: float) -> NDArray[np.float64]:
        """g_cm = φ_cm cos(θ + a_m − α_c) at wheel angle `theta` (rad); shape (n_c, n_m)."""
        return self.phi * np.cos(theta + self.phase_rad[None, :] - self.alpha_rad[:, None])

    def rows_at(self, theta: float) -> NDArray[np.float64]:
        """Each connection's full row J(t) at wheel angle `theta`; shape (n_c, n)."""
        rows = self.J0.copy()
        rows[:, self.mode_index] += self.shape_factors(theta)
        return rows

    def preload_at(self, theta: float) -> NDArray[np.float64]:
        """The static preload's generalised force Q_m cos(θ + a_m) as an n-vector."""
        f = np.zeros(self.J0.shape[1])
        f[self.mode_index] = self.preload_n * np.cos(theta + self.phase_rad)
        return f

    def stiffness_at(self, theta: float, omega: float = 0.0, bearing_factor: float = 1.0) -> NDArray[np.float64]:
        """K(t) − K0 at wheel angle `theta` and speed `omega` (rad/s): the part the integrator iterates.

        Σ_c k_c f_c (J Jᵀ − J0 J0ᵀ) − k_c P_c − diag(m Ω²) on the modes, f_c the torque factor of the gear
        bearings (`bearing_factor`; their fixed part's factor is the torque-dependent term's).
        """
        n = self.J0.shape[1]
        rows = self.rows_at(theta)
        dk = np.zeros((n, n))
        for c in range(rows.shape[0]):
            f = bearing_factor if self.torque_scaled[c] else 1.0
            k = self.stiffness[c]
            dk += k * f * (np.outer(rows[c], rows[c]) - np.outer(self.J0[c], self.J0[c]))
            dk -= k * self.embedded_mean(c, n)
        i = self.mode_index
        dk[i, i] -= self.modal_mass_kg * omega**2
        return dk

    def damping_at(self, theta: float) -> NDArray[np.float64]:
        """C(t) − C0 at wheel angle `theta` (the connection dampers' rotating part)."""
        n = self.J0.shape[1]
        rows = self.rows_at(theta)
        dc = np.zeros((n, n))
        for c in range(rows.shape[0]):
            cc = self.damping[c]
            if cc:
                dc += cc * (np.outer(rows[c], rows[c]) - np.outer(self.J0[c], self.J0[c]) - self.embedded_mean(c, n))
        return dc

    def linear_remainder(self, x: NDArray, v: NDArray, theta: float, omega: float,
                         bearing_factor: float = 1.0) -> NDArray[np.float64]:
        """The remainder of the linear connections (not the contacts), spin softening and preload at (x, v).

        Python mirror of the integrator's rotating terms (initial state, tests): ``−(ΔK_lin x + ΔC v) + Q(t)``
        with ΔK_lin the part of :meth:`stiffness_at` from the connections after the two contacts.
        """
        n = x.size
        rows = self.rows_at(theta)
        h = self.preload_at(theta)
        for c in range(2, rows.shape[0]):
            f = bearing_factor if self.torque_scaled[c] else 1.0
            k, cc = self.stiffness[c], self.damping[c]
            pm = self.embedded_mean(c, n)
            h -= k * (f * (rows[c] * (rows[c] @ x) - self.J0[c] * (self.J0[c] @ x)) - pm @ x)
            h -= cc * (rows[c] * (rows[c] @ v) - self.J0[c] * (self.J0[c] @ v) - pm @ v)
        i = self.mode_index
        h[i] += self.modal_mass_kg * omega**2 * x[i]
        return h

    def kernel_arrays(self, A: NDArray[np.float64]) -> tuple[NDArray, ...]:
        """The arrays the integrator takes (see ``newmark_chunk``): ints, per-mode, per-connection, products."""
        rot_m = np.stack([self.phase_rad, self.modal_mass_kg, self.preload_n], axis=1)
        rot_c = np.stack([self.stiffness, self.damping, np.cos(self.alpha_rad), np.sin(self.alpha_rad),
                          self.torque_scaled.astype(np.float64)], axis=1)
        return (
            np.ascontiguousarray(self.mode_index, dtype=np.int64),
            np.ascontiguousarray(rot_m),
            np.ascontiguousarray(rot_c),
            np.ascontiguousarray(self.J0),
            np.ascontiguousarray(self.J0 @ A.T),  # rows A J0_c (A symmetric up to round-off; J0 A^T = (A J0)^T)
            np.ascontiguousarray(self.phi),
            np.ascontiguousarray(self.mean_products()),
            np.ascontiguousarray(A[:, self.mode_index]),
        )


def static_preload(params, wheelset_modes) -> tuple[NDArray[np.float64], dict[str, float]]:
    """Amplitude Q_m (N) of each rotating mode's static preload and the static forces it is made of.

    Wheel loads P0 up at the wheels; axle-box loads F_ab, the gearbox's weight on the axle F_gb and the
    gear's weight down (at the gear seat), from the wheelset's vertical balance (see the module docstring).
    """
    p = params
    g = GRAVITY
    P0 = p["static_wheel_load_n"]
    a, lc = p["pinion_offset_m"], p["c_bracket_offset_m"]
    f_gb = g * (p["housing_mass_kg"] * (1.0 - 0.5 * a / lc) + p["pinion_mass_kg"] * (1.0 - a / lc))
    f_gear = g * p["gear_mass_kg"]
    f_ab = 0.5 * (2.0 * P0 - g * (p["wheelset_mass_kg"] + p["gear_mass_kg"]) - f_gb)
    q = np.array([
        P0 * (m.left_wheel + m.right_wheel) - f_ab * (m.left_box + m.right_box) - (f_gb + f_gear) * m.gear_seat
        for m in wheelset_modes
    ])
    forces = {"wheel_load_n": P0, "axlebox_load_n": f_ab, "gearbox_on_axle_n": f_gb, "gear_weight_n": f_gear}
    if not f_ab > 0:
        raise ConfigError(
            f"[model] static_wheel_load_n={P0!r} does not carry the wheelset, gear and gearbox "
            f"({g * (p['wheelset_mass_kg'] + p['gear_mass_kg']) + f_gb:.0f} N): the axle boxes would pull"
        )
    return q, forces


def line_of_action_angle(cos_vertical: float) -> float:
    """Angle (rad) of the line of action from the vertical, from its vertical cosine."""
    return math.acos(min(max(cos_vertical, 0.0), 1.0))
