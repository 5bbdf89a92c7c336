"""Fixed-step Newmark average-acceleration integrator (numba) for M x'' + C x' + K0 x = f(t) + h(x, x', t).

The linear(ised) part (M, C, K0) is implicit with a constant effective matrix
``K_eff = K0 + (2/dt) C + (4/dt^2) M`` inverted once; the time-varying and nonlinear remainder
``h`` (mesh-stiffness variation and transmission error, nonlinear Hertz contact with contact loss,
torque-dependent bearing stiffness, speed-dependent creep damping) is iterated to convergence at
every step (fixed point ``x = base + K_eff^-1 h(x)``, a contraction because every remainder
stiffness is far below ``4 M / dt^2``). Average acceleration (γ = 1/2, β = 1/4) is unconditionally
stable and conserves the energy of an undamped linear system exactly.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["TERM_NAMES", "newmark_chunk", "no_rotation"]

#: term codes reported when a step fails (index of the largest remainder contribution)
TERM_NAMES = (
    "time-varying mesh stiffness / transmission error",
    "left wheel-rail contact",
    "right wheel-rail contact",
    "torque-dependent bearing stiffness",
    "creep damping",
    "linear forcing",
    "rotating wheelset bending modes",
)


@njit(cache=True, fastmath=False)
def newmark_chunk(
    A,
    P,
    Q,
    R,
    AB,
    U,
    x,
    v,
    a,
    dt,
    Aw,
    Ajl,
    Ajr,
    Ajpb,
    Ajgb,
    w,
    km0,
    kmesh,
    te,
    cmesh,
    jl,
    jr,
    rl,
    rr,
    hertz,
    g_hertz,
    p0,
    delta0,
    kh,
    jpb,
    kpb0,
    jgb,
    kgb0,
    kbfac,
    tds,
    i_creep,
    c0_creep,
    ccreep,
    Oa,
    Ov,
    Ox,
    y,
    fint,
    iterate,
    tol,
    max_iter,
    backlash,
    rot_i,
    rot_m,
    rot_c,
    rot_J0,
    rot_AJ0,
    rot_phi,
    rot_P,
    rot_A,
    theta,
    omega,
    Orot,
):
    """Advance the state (x, v, a) over ``U.shape[0]`` steps in place; fill outputs ``y`` and ``fint``.

    `backlash` < 0: the mesh is a linear spring (teeth always in contact). `backlash` >= 0 (m, along
    the line of action): the teeth separate, the elastic mesh force k(t) (u - e) acts only on the drive
    flank (u - e > 0) or the coast flank (u - e < -backlash), k(t) (u - e + backlash) there, and is zero
    in between; the mesh damping c u' stays on (the oil film).

    Rotating wheelset modes (``rot_i`` non-empty; vibkit.model.rotating): ``rot_i`` their DOF indices,
    ``rot_m[m] = (phase, modal mass, preload)``, ``rot_c[c] = (k, c, cos alpha, sin alpha, torque-scaled)``
    per connection (0, 1 the contacts, whose rows `jl`, `jr` then hold only their fixed parts), ``rot_J0``
    the fixed rows, ``rot_AJ0`` their products with A, ``rot_phi`` the mode shapes per connection,
    ``rot_P`` the rotation averages held in K0, ``rot_A = A[:, rot_i]``, `theta` / `omega` the wheel angle
    (rad) and speed (rad/s) per step, ``Orot`` the outputs per unit q cos(theta + a). The remainder adds, per
    linear connection, -k f [J0 u_r + sum_m g_m u e_m] + k P q (and the same in c with the velocities), g_m
    = phi cos(theta + a_m - alpha), u_r = sum g q; per contact g_m (F - P0) + k_H P q on the modes; the
    spin softening m omega^2 q and the preload Q cos(theta + a). Empty arrays: the fixed frame, unchanged.

    Returns ``(status, step, term)``: status 0 ok, 1 non-finite state, 2 fixed point did not converge,
    3 state beyond 1 m / 1 rad (diverged); `term` indexes :data:`TERM_NAMES`.
    """
    n = x.shape[0]
    nsteps = U.shape[0]
    nin = U.shape[1]
    nout = Oa.shape[0]
    base = np.empty(n)
    xi = np.empty(n)
    xnew = np.empty(n)
    vi = np.empty(n)
    anew = np.empty(n)
    c_v = 2.0 / dt
    c_a = 4.0 / (dt * dt)
    terms = np.zeros(7)
    nrot = rot_i.shape[0]
    ncon = rot_c.shape[0]
    cs = np.empty(nrot)
    sn = np.empty(nrot)
    g = np.empty((ncon, nrot))
    coef_j = np.empty(ncon)
    coef_m = np.empty(nrot)
    for s in range(nsteps):
        if nrot > 0:
            for m in range(nrot):
                cs[m] = np.cos(theta[s] + rot_m[m, 0])
                sn[m] = np.sin(theta[s] + rot_m[m, 0])
            for c in range(ncon):
                for m in range(nrot):
                    # cos(theta + a - alpha) = cos(theta + a) cos(alpha) + sin(theta + a) sin(alpha)
                    g[c, m] = rot_phi[c, m] * (cs[m] * rot_c[c, 2] + sn[m] * rot_c[c, 3])
        # linear part: base = A B u + P x + Q v + R a
        for i in range(n):
            acc = 0.0
            for k in range(nin):
                acc += AB[i, k] * U[s, k]
            for j in range(n):
                acc += P[i, j] * x[j]
            for j in range(n):
                acc += Q[i, j] * v[j]
            for j in range(n):
                acc += R[i, j] * a[j]
            base[i] = acc
        # predictor
        for i in range(n):
            xi[i] = x[i] + dt * v[i] + 0.5 * dt * dt * a[i]
        converged = False
        fl = 0.0
        fr = 0.0
        fm = 0.0
        for _it in range(max_iter):
            for i in range(n):
                vi[i] = c_v * (xi[i] - x[i]) - v[i]
            # mesh: h = -w [k(t) (u - e) - k0 u]
            um = 0.0
            umd = 0.0
            for i in range(n):
                um += w[i] * xi[i]
                umd += w[i] * vi[i]
            hm = -(kmesh[s] - km0) * um + kmesh[s] * te[s]
            fm = kmesh[s] * (um - te[s]) + cmesh * umd
            if backlash >= 0.0:
                dm = um - te[s]
                fel = 0.0
                if dm > 0.0:
                    fel = kmesh[s] * dm
                elif dm < -backlash:
                    fel = kmesh[s] * (dm + backlash)
                # the linear part holds km0 u; the remainder makes it the flank force (the mesh damping,
                # the oil film's, stays on: the force is then continuous in the state and the step a contraction)
                hm = km0 * um - fel
                fm = fel + cmesh * umd
            # contacts
            ul = 0.0
            ur = 0.0
            for i in range(n):
                ul += jl[i] * xi[i]
                ur += jr[i] * xi[i]
            # rotating modes: the contact compression's turning part (jl, jr hold the fixed rows)
            ult = ul
            urt = ur
            url = 0.0
            urr = 0.0
            if nrot > 0:
                for m in range(nrot):
                    url += g[0, m] * xi[rot_i[m]]
                    urr += g[1, m] * xi[rot_i[m]]
                ult = ul + url
                urt = ur + urr
            if hertz:
                dl = delta0 + rl[s] - ult
                dr = delta0 + rr[s] - urt
                fl = (dl / g_hertz) ** 1.5 if dl > 0.0 else 0.0
                fr = (dr / g_hertz) ** 1.5 if dr > 0.0 else 0.0
                hl = fl - p0 + kh * ul
                hr = fr - p0 + kh * ur
            else:
                hl = kh * rl[s]
                hr = kh * rr[s]
                if nrot > 0:
                    hl = kh * (rl[s] - url)
                    hr = kh * (rr[s] - urr)
                fl = p0 + kh * (rl[s] - ult)
                fr = p0 + kh * (rr[s] - urt)
            # torque-dependent bearings
            hb1 = 0.0
            hb2 = 0.0
            if tds:
                ub1 = 0.0
                ub2 = 0.0
                for i in range(n):
                    ub1 += jpb[i] * xi[i]
                    ub2 += jgb[i] * xi[i]
                hb1 = -(kbfac[s] - 1.0) * kpb0 * ub1
                hb2 = -(kbfac[s] - 1.0) * kgb0 * ub2
            hc = 0.0
            if i_creep >= 0:
                hc = -(ccreep[s] - c0_creep) * vi[i_creep]
            if nrot > 0:
                # modes: contacts' turning rows, spin softening, static preload
                for m in range(nrot):
                    coef_m[m] = (
                        g[0, m] * (fl - p0)
                        + g[1, m] * (fr - p0)
                        + rot_m[m, 1] * omega[s] * omega[s] * xi[rot_i[m]]
                        + rot_m[m, 2] * cs[m]
                    )
                    for m2 in range(nrot):
                        coef_m[m] += kh * (rot_P[0, m, m2] + rot_P[1, m, m2]) * xi[rot_i[m2]]
                coef_j[0] = 0.0
                coef_j[1] = 0.0
                # linear connections: -k f (J J^T - J0 J0^T) x + k P q, and the same in c with the velocities
                trot = 0.0
                for c in range(2, ncon):
                    kc = rot_c[c, 0]
                    if tds and rot_c[c, 4] > 0.0:
                        kc = kc * kbfac[s]
                    cc = rot_c[c, 1]
                    u0 = 0.0
                    ud0 = 0.0
                    for i in range(n):
                        u0 += rot_J0[c, i] * xi[i]
                        ud0 += rot_J0[c, i] * vi[i]
                    urc = 0.0
                    urdc = 0.0
                    for m in range(nrot):
                        urc += g[c, m] * xi[rot_i[m]]
                        urdc += g[c, m] * vi[rot_i[m]]
                    uc = u0 + urc
                    udc = ud0 + urdc
                    coef_j[c] = -kc * urc - cc * urdc
                    trot += abs(coef_j[c])
                    for m in range(nrot):
                        pq = 0.0
                        pv = 0.0
                        for m2 in range(nrot):
                            pq += rot_P[c, m, m2] * xi[rot_i[m2]]
                            pv += rot_P[c, m, m2] * vi[rot_i[m2]]
                        coef_m[m] += -kc * g[c, m] * uc + rot_c[c, 0] * pq - cc * g[c, m] * udc + cc * pv
                for m in range(nrot):
                    trot += abs(coef_m[m])
                terms[6] = trot
            terms[0] = abs(hm)
            terms[1] = abs(hl)
            terms[2] = abs(hr)
            terms[3] = abs(hb1) + abs(hb2)
            terms[4] = abs(hc)
            # new iterate
            dmax = 0.0
            xmax = 0.0
            # x = base + A h with h = w hm + jl hl + jr hr + jpb hb1 + jgb hb2 + e_creep hc (sparse:
            # the products A w, A jl, ... are precomputed)
            for i in range(n):
                acc = (
                    base[i] + Aw[i] * hm + Ajl[i] * hl + Ajr[i] * hr + Ajpb[i] * hb1 + Ajgb[i] * hb2
                )
                if i_creep >= 0:
                    acc += A[i, i_creep] * hc
                if nrot > 0:
                    for c in range(2, ncon):
                        acc += rot_AJ0[c, i] * coef_j[c]
                    for m in range(nrot):
                        acc += rot_A[i, m] * coef_m[m]
                xnew[i] = acc
                d = abs(acc - xi[i])
                if d > dmax:
                    dmax = d
                if abs(acc) > xmax:
                    xmax = abs(acc)
            for i in range(n):
                xi[i] = xnew[i]
            if not iterate:
                converged = True
                break
            if dmax <= tol * xmax + 1e-18:
                converged = True
                break
        # finite / bounded checks
        bad = 0
        for i in range(n):
            if not np.isfinite(xi[i]):
                bad = 1
                break
            if abs(xi[i]) > 1.0:
                bad = 3
        if bad == 0 and not converged:
            bad = 2
        if bad != 0:
            best = 0
            for k in range(5):
                if not np.isfinite(terms[k]):
                    best = k
                    break
                if terms[k] > terms[best]:
                    best = k
            if best == 0 and terms[0] == 0.0:
                best = 5
            if nrot > 0 and (not np.isfinite(terms[6]) or terms[6] > terms[best]):
                best = 6
            return bad, s, best
        # accelerations and velocities
        for i in range(n):
            anew[i] = c_a * (xi[i] - x[i] - dt * v[i]) - a[i]
            v[i] = c_v * (xi[i] - x[i]) - v[i]
            x[i] = xi[i]
            a[i] = anew[i]
        for o in range(nout):
            acc = 0.0
            for j in range(n):
                acc += Oa[o, j] * a[j] + Ov[o, j] * v[j] + Ox[o, j] * x[j]
            for m in range(nrot):
                acc += Orot[o, m] * cs[m] * x[rot_i[m]]
            y[s, o] = acc
        fint[s, 0] = fl
        fint[s, 1] = fr
        fint[s, 2] = fm
    return 0, nsteps, 0


def no_rotation(n: int, nout: int, nsteps: int) -> tuple[np.ndarray, ...]:
    """The kernel's rotating-mode arguments for a model without them (the fixed frame)."""
    return (
        np.zeros(0, dtype=np.int64),
        np.zeros((0, 3)),
        np.zeros((0, 5)),
        np.zeros((0, n)),
        np.zeros((0, n)),
        np.zeros((0, 0)),
        np.zeros((0, 0, 0)),
        np.zeros((n, 0)),
        np.zeros(nsteps),
        np.zeros(nsteps),
        np.zeros((nout, 0)),
    )


def newmark_matrices(
    M: np.ndarray, C: np.ndarray, K: np.ndarray, dt: float
) -> tuple[np.ndarray, ...]:
    """(A, P, Q, R) with A = K_eff^-1 and x_{n+1} = A f + P x_n + Q v_n + R a_n (average acceleration)."""
    keff = K + (2.0 / dt) * C + (4.0 / dt**2) * M
    A = np.linalg.inv(keff)
    AM = A @ M
    AC = A @ C
    P = (4.0 / dt**2) * AM + (2.0 / dt) * AC
    Q = (4.0 / dt) * AM + AC
    R = AM.copy()
    return A, P, Q, R


def integrate_linear(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    force: np.ndarray,
    dt: float,
    x0: np.ndarray,
    v0: np.ndarray,
    *,
    rotating=None,
    theta: np.ndarray | None = None,
    omega: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate a linear system ``M x'' + C x' + K x = f(t)`` with the model's kernel (no remainder).

    With `rotating` (a :class:`vibkit.model.rotating.RotatingWheelset` on these DOFs, its contacts'
    stiffness taken as 0: only its linear connections, spin softening and preload act) and the wheel
    angle `theta` / speed `omega` (rad, rad/s, shape (nsteps,)), the system is ``M x'' + (C + ΔC(t)) x'
    + (K + ΔK(t)) x = f(t) + Q(t)``, iterated at each step.

    Parameters
    ----------
    M, C, K : ndarray, shape (n, n)
    force : ndarray, shape (nsteps, n)
        Force at the end of each step (``f(t_{k+1})``, k = 0..nsteps-1).
    dt : float
        Step in s.
    x0, v0 : ndarray, shape (n,)
        Initial displacement and velocity (the initial acceleration is made consistent).

    Returns
    -------
    x, v, a : ndarray, shape (nsteps, n)
        State after each step.
    """
    n = M.shape[0]
    A, P, Q, R = newmark_matrices(M, C, K, dt)
    f = np.ascontiguousarray(force, dtype=np.float64)
    x = np.array(x0, dtype=np.float64)
    v = np.array(v0, dtype=np.float64)
    a = np.linalg.solve(M, -C @ v - K @ x)  # f(t0) = 0 assumed by the caller's convention
    if rotating is not None:  # theta, omega at the end of each step: the start is one step before the first
        th0 = float(theta[0] - omega[0] * dt)
        a = np.linalg.solve(M, -C @ v - K @ x + rotating.linear_remainder(x, v, th0, float(omega[0])))
    eye = np.eye(n)
    zeros_n = np.zeros(n)
    nsteps = f.shape[0]
    z = np.zeros(nsteps)
    ones = np.ones(nsteps)
    out = np.empty((nsteps, 3 * n))
    fint = np.empty((nsteps, 3))
    Oa = np.vstack([np.zeros((2 * n, n)), eye])
    Ov = np.vstack([np.zeros((n, n)), eye, np.zeros((n, n))])
    Ox = np.vstack([eye, np.zeros((2 * n, n))])
    status, step, term = newmark_chunk(
        A,
        P,
        Q,
        R,
        A.copy(),
        f,
        x,
        v,
        a,
        dt,
        zeros_n,
        zeros_n,
        zeros_n,
        zeros_n,
        zeros_n,
        zeros_n,
        0.0,
        z,
        z,
        0.0,
        zeros_n,
        zeros_n,
        z,
        z,
        False,
        1.0,
        0.0,
        0.0,
        0.0,
        zeros_n,
        0.0,
        zeros_n,
        0.0,
        ones,
        False,
        -1,
        0.0,
        z,
        Oa,
        Ov,
        Ox,
        out,
        fint,
        rotating is not None,
        1e-12,
        50 if rotating is not None else 1,
        -1.0,
        *(
            no_rotation(n, Oa.shape[0], nsteps)
            if rotating is None
            else (*rotating.kernel_arrays(A), np.ascontiguousarray(theta, dtype=np.float64),
                  np.ascontiguousarray(omega, dtype=np.float64), np.zeros((Oa.shape[0], rotating.n_modes)))
        ),
    )
    if status != 0:
        raise FloatingPointError(
            f"linear integration failed at step {step} (status {status}, term {TERM_NAMES[term]})"
        )
    return out[:, :n], out[:, n : 2 * n], out[:, 2 * n :]
