"""Three independent re-implementations of quadjax's reduced-model MIT-HOSM closed loop.

They are written from ``docs/model.md`` and the paper's equations (not by calling
quadjax) and do the same arithmetic as one control step of quadjax (``step`` in
``quadjax/core/_loop.py``, which chains the blocks of ``_planner``, ``_adaptive``,
``_mechanisms``, ``_differentiator``, ``_reference``, ``_models`` and ``_metrics``) in the
same order, so that in float64
they give the same L2 indices (checked by ``throughput.py``; see the README for the level
that holds):

* :func:`run_numpy`: NumPy, vectorised over members, a Python loop over time.
* :func:`run_python`: a plain per-member Python loop over scalars (``math`` module), the
  way a paper script is usually written.
* :func:`run_numba`: numba ``parallel=True``, ``prange`` over members, each member's whole
  horizon in compiled scalar code: the hand-compiled reference.
* :func:`run_numba_explog`: the same kernel with the fractional powers ``|x|^p`` computed
  as quadjax does in float32, ``exp(p log x)`` (``sqrt`` for p = 1/2) instead of libm's
  ``pow`` (still ``fastmath=False``), and :func:`run_numba_cbrt` with quadjax's float64
  rule (``cbrt(x)²`` for 2/3, ``sqrt(cbrt(x))`` for 1/6): baselines that do the same
  arithmetic, so the fastest of the numba kernels is the one to beat.

Scope: the paper preset ``qj.paper()`` (circle trajectory, Bresciani vehicle), reduced model
(Eqs 6–7 and ``Θ̈ = −C1 Θ̇ + C2 u``, ``z ≡ z_d``), the planner of Eqs 8–12, the adaptive PD
law (Eq 13) with the reference model and the ``paper`` sensitivity filter
(``r = Θ − Θmc``), the MIT-HOSM mechanism in its ``paper`` form (``s = α H``, Eq 29) on the
second-order Levant differentiator (Eq 28), forward Euler for everything with one
sub-step, and the L2 accumulators of Eqs 30–31 over ``t_k ≥ t0``.  Exact mode only
(``sign(0) = 0``, ``|0|^p = 0``).  Members differ by ``mechanism.alpha_p`` (one value per
member, the same on the three axes); every other number is shared.

Step order (``docs/model.md``, time stepping: "everything advances together from the
values at t_k"; ``quadjax/core/_loop.py``, ``step``), per control step ``k`` with ``t_k = k dt``:

1. desired motion ``p_d, v_d, a_d, ψ_d`` at ``t_k``; planner → ``Θc``; ``Θ̇c`` is the
   backward difference ``(Θc − Θc_prev)/dt`` (0 at ``k = 0``);
2. ``e = Θmc − Θ``, ``e_c = Θc − Θ``, normalised control ``a = κp e_c + κd (Θ̇c − Θ̇)``
   (``κ = C2 k̂``), ``u = a / C2``;
3. ``σ = Θ̇mc − Θ̇ + kΘ e``; ``H`` from the differentiator's current ``(x0, x1, x2)``;
   the differentiator advances on ``σ``;
4. gains, reference model and sensitivity filter advance from their ``t_k`` values;
5. the plant advances one Euler step with ``a`` held, from its ``t_k`` values;
6. ``e², e_c², u², (p_d − p)²`` at ``t_k`` are added to the sums if ``t_k ≥ t0``.

Returned metrics (as ``quadjax.Metrics``): ``l2_e``, ``l2_ec`` [deg], ``l2_u``
[rad²/s²], ``pos_rms`` [m], each of shape ``(B, 3)``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = [
    "Params",
    "paper_params",
    "run_numpy",
    "run_python",
    "run_numba",
    "run_numba_explog",
    "run_numba_cbrt",
    "METRIC_NAMES",
    "NUMBA_VARIANTS",
]

METRIC_NAMES = ("l2_e", "l2_ec", "l2_u", "pos_rms")
RAD2DEG = 180.0 / math.pi
_L = 20.0  # Lipschitz bound behind the default differentiator gains (docs/model.md, Levant differentiators)


@dataclasses.dataclass(frozen=True)
class Params:
    """The numbers the baselines need (the defaults of ``qj.paper()``), primitives only.

    Per-axis quantities are the same on the three axes in the paper preset, except the
    control effectiveness ``C2``, which is derived in :meth:`c2`.
    """

    # vehicle
    mass: float = 1.0
    arm: float = 0.24  # l [m]
    ix: float = 8.1e-3
    iy: float = 8.1e-3
    iz: float = 14.2e-3
    b: float = 54.2e-6
    d: float = 1.1e-6
    g: float = 9.81
    c1: float = 0.5  # rotational damping [1/s]
    # reference model
    zeta: float = 0.8
    omega_n: float = 5.0
    # adaptation (normalised: gamma = γ C2², κ = C2 k̂)
    gamma_p: float = 5e4
    gamma_d: float = 5e4
    k_theta: float = 2.0
    kp0_scale: float = 0.5
    kd0_scale: float = 0.5
    # HOSM (αp is per member, passed separately)
    alpha_v: float = 0.005
    # second-order Levant differentiator
    lambda0: float = 2.0 * _L ** (1 / 3)
    lambda1: float = 1.5 * _L**0.5
    lambda2: float = 1.1 * _L
    # planner
    kp_x: float = 1.0
    kd_x: float = 1.5
    kp_y: float = 1.0
    kd_y: float = 1.5
    # circle trajectory
    radius: float = 2.0
    omega: float = 0.5
    altitude: float = 1.0
    yaw: float = math.radians(5.0)
    # time stepping
    dt: float = 1e-3
    duration: float = 40.0
    t0: float = 0.0

    def c2(self):
        """``C2 = (l b/Ix, l b/Iy, d/Iz)`` (roll, pitch, yaw)."""
        return (self.arm * self.b / self.ix, self.arm * self.b / self.iy, self.d / self.iz)

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.dt))


def paper_params(duration: float = 40.0) -> Params:
    return Params(duration=float(duration))


def _sign(x):
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


# ============================================================================ NumPy


def run_numpy(p: Params, alpha_p) -> dict:
    """NumPy, vectorised over members (axis arrays of shape (3, B)), loop over time."""
    alpha_p = np.asarray(alpha_p, dtype=np.float64)
    B = alpha_p.shape[0]
    f8 = np.float64
    c2 = np.asarray(p.c2(), f8)[:, None]  # (3, 1)
    ap = np.broadcast_to(alpha_p[None, :], (3, B))
    dt = p.dt
    wn, zeta = p.omega_n, p.zeta
    two_zw_neg = -2 * zeta * wn  # the filter's  -2 ζ ωn
    two_zw = 2 * zeta * wn
    wn2 = wn**2
    p23, p12, p16 = 2.0 / 3.0, 0.5, 1.0 / 6.0
    z3 = lambda: np.zeros((3, B), f8)  # noqa: E731
    # plant (x, y only: z ≡ z_d in the reduced model)
    x = np.zeros(B)
    y = np.zeros(B)
    vx = np.zeros(B)
    vy = np.zeros(B)  # noqa: E702
    ang, rate = z3(), z3()
    # controller
    mc, dmc, xi, dxi = z3(), z3(), z3(), z3()
    kap = np.full((3, B), p.kp0_scale * wn**2)
    kad = np.full((3, B), p.kd0_scale * (2 * zeta * wn - p.c1))
    prev = z3()
    x0, x1, x2 = z3(), z3(), z3()
    e2, ec2, u2 = z3(), z3(), z3()
    px2 = np.zeros(B)
    py2 = np.zeros(B)  # noqa: E702
    n = 0.0
    cy, sy = math.cos(p.yaw), math.sin(p.yaw)
    rw, rww = -p.radius * p.omega, -p.radius * p.omega * p.omega
    for k in range(p.n_steps):
        t = k * dt
        c, s = math.cos(p.omega * t), math.sin(p.omega * t)
        xd, yd = p.radius * c, p.radius * s
        vxd, vyd = rw * s, p.radius * p.omega * c
        axd, ayd = rww * c, rww * s
        ax_c = p.kp_x * (xd - x) + p.kd_x * (vxd - vx) + axd
        ay_c = p.kp_y * (yd - y) + p.kd_y * (vyd - vy) + ayd
        thc = np.stack([(ax_c * sy - ay_c * cy) / p.g, (ax_c * cy + ay_c * sy) / p.g, np.full(B, p.yaw)])
        dthc = (thc - prev) / dt if k > 0 else z3()
        e = mc - ang
        ec = thc - ang
        a = kap * ec + kad * (dthc - rate)
        u = a / c2
        sigma = dmc - rate + p.k_theta * e
        # Eq 29: H = x2 + 2 (|x1|³ + |x0|²)^(1/6) sign(x1 + ⌈x0⌋^(2/3))
        a0, a1 = np.abs(x0), np.abs(x1)
        h = x2 + 2.0 * (a1 * a1 * a1 + a0 * a0) ** p16 * np.sign(x1 + a0**p23 * np.sign(x0))
        # Eq 28 on σ
        d0 = x0 - sigma
        v0 = -p.lambda0 * (np.abs(d0) ** p23 * np.sign(d0)) + x1
        d1 = x1 - v0
        v1 = -p.lambda1 * (np.abs(d1) ** p12 * np.sign(d1)) + x2
        dx2 = -p.lambda2 * np.sign(x2 - v1)
        s_p, s_d = ap * h, p.alpha_v * h
        r = ang - mc
        ddxi = two_zw_neg * dxi - wn2 * xi + r
        kap_n = kap - dt * p.gamma_p * xi * s_p
        kad_n = kad - dt * p.gamma_d * dxi * s_d
        ddmc = wn2 * (thc - mc) - two_zw * dmc
        # plant derivatives at t_k
        phi, th, psi = ang[0], ang[1], ang[2]
        acx = p.g * (th * np.cos(psi) + phi * np.sin(psi))
        acy = p.g * (th * np.sin(psi) - phi * np.cos(psi))
        dang_rate = -p.c1 * rate + a
        # metrics at t_k
        if t >= p.t0 - 0.25 * dt:
            e2 += e * e
            ec2 += ec * ec
            u2 += u * u
            ex, ey = xd - x, yd - y
            px2 += ex * ex
            py2 += ey * ey
            n += 1.0
        # advance everything from the t_k values
        x0, x1, x2 = x0 + dt * v0, x1 + dt * v1, x2 + dt * dx2
        kap, kad = kap_n, kad_n
        mc, dmc = mc + dt * dmc, dmc + dt * ddmc
        xi, dxi = xi + dt * dxi, dxi + dt * ddxi
        prev = thc
        x, y = x + dt * vx, y + dt * vy
        vx, vy = vx + dt * acx, vy + dt * acy
        ang, rate = ang + dt * rate, rate + dt * dang_rate
    n = max(n, 1.0)
    pos2 = np.stack([px2, py2, np.zeros(B)])
    return dict(
        l2_e=(np.sqrt(e2 / n) * RAD2DEG).T,
        l2_ec=(np.sqrt(ec2 / n) * RAD2DEG).T,
        l2_u=np.sqrt(u2 / n).T,
        pos_rms=np.sqrt(pos2 / n).T,
    )


# =================================================================== per-member Python


def _python_member(p: Params, alpha_p: float):
    """One member, plain Python floats and lists of three (roll, pitch, yaw)."""
    dt = p.dt
    wn, zeta = p.omega_n, p.zeta
    c2 = p.c2()
    x = y = vx = vy = 0.0
    ang = [0.0, 0.0, 0.0]
    rate = [0.0, 0.0, 0.0]
    mc = [0.0, 0.0, 0.0]
    dmc = [0.0, 0.0, 0.0]
    xi = [0.0, 0.0, 0.0]
    dxi = [0.0, 0.0, 0.0]
    kap = [p.kp0_scale * wn**2] * 3
    kad = [p.kd0_scale * (2 * zeta * wn - p.c1)] * 3
    prev = [0.0, 0.0, 0.0]
    x0 = [0.0, 0.0, 0.0]
    x1 = [0.0, 0.0, 0.0]
    x2 = [0.0, 0.0, 0.0]
    e2 = [0.0, 0.0, 0.0]
    ec2 = [0.0, 0.0, 0.0]
    u2 = [0.0, 0.0, 0.0]
    px2 = py2 = 0.0
    n = 0.0
    cy, sy = math.cos(p.yaw), math.sin(p.yaw)
    for k in range(p.n_steps):
        t = k * dt
        c, s = math.cos(p.omega * t), math.sin(p.omega * t)
        xd, yd = p.radius * c, p.radius * s
        vxd, vyd = -p.radius * p.omega * s, p.radius * p.omega * c
        axd, ayd = -p.radius * p.omega * p.omega * c, -p.radius * p.omega * p.omega * s
        ax_c = p.kp_x * (xd - x) + p.kd_x * (vxd - vx) + axd
        ay_c = p.kp_y * (yd - y) + p.kd_y * (vyd - vy) + ayd
        thc = [(ax_c * sy - ay_c * cy) / p.g, (ax_c * cy + ay_c * sy) / p.g, p.yaw]
        phi, th, psi = ang
        acx = p.g * (th * math.cos(psi) + phi * math.sin(psi))
        acy = p.g * (th * math.sin(psi) - phi * math.cos(psi))
        inside = t >= p.t0 - 0.25 * dt
        for j in range(3):
            dthc = (thc[j] - prev[j]) / dt if k > 0 else 0.0
            e = mc[j] - ang[j]
            ec = thc[j] - ang[j]
            a = kap[j] * ec + kad[j] * (dthc - rate[j])
            u = a / c2[j]
            sigma = dmc[j] - rate[j] + p.k_theta * e
            a0, a1 = abs(x0[j]), abs(x1[j])
            h = x2[j] + 2.0 * (a1 * a1 * a1 + a0 * a0) ** (1.0 / 6.0) * _sign(x1[j] + a0 ** (2.0 / 3.0) * _sign(x0[j]))
            d0 = x0[j] - sigma
            v0 = -p.lambda0 * (abs(d0) ** (2.0 / 3.0) * _sign(d0)) + x1[j]
            d1 = x1[j] - v0
            v1 = -p.lambda1 * (math.sqrt(abs(d1)) * _sign(d1)) + x2[j]
            dx2 = -p.lambda2 * _sign(x2[j] - v1)
            ddxi = -2 * zeta * wn * dxi[j] - wn**2 * xi[j] + (ang[j] - mc[j])
            kap[j] = kap[j] - dt * p.gamma_p * xi[j] * (alpha_p * h)
            kad[j] = kad[j] - dt * p.gamma_d * dxi[j] * (p.alpha_v * h)
            ddmc = wn**2 * (thc[j] - mc[j]) - 2 * zeta * wn * dmc[j]
            if inside:
                e2[j] += e * e
                ec2[j] += ec * ec
                u2[j] += u * u
            x0[j], x1[j], x2[j] = x0[j] + dt * v0, x1[j] + dt * v1, x2[j] + dt * dx2
            mc[j], dmc[j] = mc[j] + dt * dmc[j], dmc[j] + dt * ddmc
            xi[j], dxi[j] = xi[j] + dt * dxi[j], dxi[j] + dt * ddxi
            prev[j] = thc[j]
            ang[j], rate[j] = ang[j] + dt * rate[j], rate[j] + dt * (-p.c1 * rate[j] + a)
        if inside:
            ex, ey = xd - x, yd - y
            px2 += ex * ex
            py2 += ey * ey
            n += 1.0
        x, y, vx, vy = x + dt * vx, y + dt * vy, vx + dt * acx, vy + dt * acy
    n = max(n, 1.0)
    return (
        [math.sqrt(v / n) * RAD2DEG for v in e2],
        [math.sqrt(v / n) * RAD2DEG for v in ec2],
        [math.sqrt(v / n) for v in u2],
        [math.sqrt(px2 / n), math.sqrt(py2 / n), 0.0],
    )


def run_python(p: Params, alpha_p) -> dict:
    """A plain Python loop over members, each a Python loop over time."""
    rows = [_python_member(p, float(a)) for a in np.asarray(alpha_p, dtype=np.float64)]
    return {name: np.array([r[i] for r in rows]) for i, name in enumerate(METRIC_NAMES)}


# ============================================================================ numba

_numba_kernels: dict = {}
#: name -> fractional-power rule of each numba kernel (``pow``: libm; ``explog``: quadjax's).
NUMBA_VARIANTS = {"numba": "pow", "numba_explog": "explog", "numba_cbrt": "cbrt"}


def _build_numba(powers: str = "pow"):
    import numba
    from numba import njit, prange

    @njit(inline="always")
    def sgn(x):
        return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)

    if powers == "explog":

        @njit(inline="always")
        def spow(a, q):  # a >= 0; quadjax's _math.spow: sqrt for 1/2, else exp(q log a); 0 at 0
            if q == 0.5:
                return math.sqrt(a)
            return math.exp(q * math.log(a)) if a > 0.0 else 0.0
    elif powers == "cbrt":

        @njit(inline="always")
        def spow(a, q):  # a >= 0; quadjax's float64 rule: sqrt for 1/2, the thirds and sixths from a cube root
            if a <= 0.0:
                return 0.0
            if q == 0.5:
                return math.sqrt(a)
            c = np.cbrt(a)
            if q == 2.0 / 3.0:
                return c * c
            if q == 1.0 / 6.0:
                return math.sqrt(c)
            return math.exp(q * math.log(a))
    else:

        @njit(inline="always")
        def spow(a, q):  # a >= 0; pow(0, q) = 0 for q > 0
            return math.pow(a, q)

    @njit(parallel=True, fastmath=False, error_model="numpy", cache=False)
    def kernel(alpha_p, c2, cst, n_steps, out):
        (dt, wn, zeta, c1, gp, gd, kth, kp0, kd0, av, l0, l1, l2, kpx, kdx, kpy, kdy, rad, om, yaw, g, t0) = (
            cst[0],
            cst[1],
            cst[2],
            cst[3],
            cst[4],
            cst[5],
            cst[6],
            cst[7],
            cst[8],
            cst[9],
            cst[10],
            cst[11],
            cst[12],
            cst[13],
            cst[14],
            cst[15],
            cst[16],
            cst[17],
            cst[18],
            cst[19],
            cst[20],
            cst[21],
        )
        B = alpha_p.shape[0]
        two_zw_neg = -2 * zeta * wn
        two_zw = 2 * zeta * wn
        wn2 = wn**2
        p23 = 2.0 / 3.0
        p16 = 1.0 / 6.0
        cy = math.cos(yaw)
        sy = math.sin(yaw)
        rw = -rad * om
        rww = -rad * om * om
        rwp = rad * om
        for m in prange(B):
            ap = alpha_p[m]
            x = 0.0
            y = 0.0
            vx = 0.0
            vy = 0.0  # noqa: E702
            px2 = 0.0
            py2 = 0.0
            n = 0.0  # noqa: E702
            # per-axis state in scalars (axis 0 roll, 1 pitch, 2 yaw)
            st = np.zeros((16, 3))  # ang rate mc dmc xi dxi kap kad prev x0 x1 x2 e2 ec2 u2 -
            for j in range(3):
                st[6, j] = kp0 * wn**2
                st[7, j] = kd0 * (2 * zeta * wn - c1)
            for k in range(n_steps):
                t = k * dt
                c = math.cos(om * t)
                s = math.sin(om * t)
                xd = rad * c
                yd = rad * s
                ax_c = kpx * (xd - x) + kdx * (rw * s - vx) + rww * c
                ay_c = kpy * (yd - y) + kdy * (rwp * c - vy) + rww * s
                phi = st[0, 0]
                th = st[0, 1]
                psi = st[0, 2]
                cps = math.cos(psi)
                sps = math.sin(psi)
                acx = g * (th * cps + phi * sps)
                acy = g * (th * sps - phi * cps)
                inside = t >= t0 - 0.25 * dt
                for j in range(3):
                    if j == 0:
                        thc = (ax_c * sy - ay_c * cy) / g
                    elif j == 1:
                        thc = (ax_c * cy + ay_c * sy) / g
                    else:
                        thc = yaw
                    ang = st[0, j]
                    rate = st[1, j]
                    mc = st[2, j]
                    dmc = st[3, j]  # noqa: E702
                    xi = st[4, j]
                    dxi = st[5, j]
                    kap = st[6, j]
                    kad = st[7, j]  # noqa: E702
                    x0 = st[9, j]
                    x1 = st[10, j]
                    x2 = st[11, j]  # noqa: E702
                    dthc = (thc - st[8, j]) / dt if k > 0 else 0.0
                    e = mc - ang
                    ec = thc - ang
                    a = kap * ec + kad * (dthc - rate)
                    u = a / c2[j]
                    sigma = dmc - rate + kth * e
                    a0 = abs(x0)
                    a1 = abs(x1)
                    h = x2 + 2.0 * spow(a1 * a1 * a1 + a0 * a0, p16) * sgn(x1 + spow(a0, p23) * sgn(x0))
                    d0 = x0 - sigma
                    v0 = -l0 * (spow(abs(d0), p23) * sgn(d0)) + x1
                    d1 = x1 - v0
                    v1 = -l1 * (spow(abs(d1), 0.5) * sgn(d1)) + x2
                    dx2 = -l2 * sgn(x2 - v1)
                    ddxi = two_zw_neg * dxi - wn2 * xi + (ang - mc)
                    ddmc = wn2 * (thc - mc) - two_zw * dmc
                    if inside:
                        st[12, j] += e * e
                        st[13, j] += ec * ec
                        st[14, j] += u * u
                    st[6, j] = kap - dt * gp * xi * (ap * h)
                    st[7, j] = kad - dt * gd * dxi * (av * h)
                    st[9, j] = x0 + dt * v0
                    st[10, j] = x1 + dt * v1
                    st[11, j] = x2 + dt * dx2
                    st[2, j] = mc + dt * dmc
                    st[3, j] = dmc + dt * ddmc
                    st[4, j] = xi + dt * dxi
                    st[5, j] = dxi + dt * ddxi
                    st[8, j] = thc
                    st[0, j] = ang + dt * rate
                    st[1, j] = rate + dt * (-c1 * rate + a)
                if inside:
                    ex = xd - x
                    ey = yd - y
                    px2 += ex * ex
                    py2 += ey * ey
                    n += 1.0
                x, y, vx, vy = x + dt * vx, y + dt * vy, vx + dt * acx, vy + dt * acy
            n = max(n, 1.0)
            for j in range(3):
                out[0, m, j] = math.sqrt(st[12, j] / n) * (180.0 / math.pi)
                out[1, m, j] = math.sqrt(st[13, j] / n) * (180.0 / math.pi)
                out[2, m, j] = math.sqrt(st[14, j] / n)
            out[3, m, 0] = math.sqrt(px2 / n)
            out[3, m, 1] = math.sqrt(py2 / n)
            out[3, m, 2] = 0.0

    return numba, kernel


def _numba_constants(p: Params):
    return np.array(
        [
            p.dt,
            p.omega_n,
            p.zeta,
            p.c1,
            p.gamma_p,
            p.gamma_d,
            p.k_theta,
            p.kp0_scale,
            p.kd0_scale,
            p.alpha_v,
            p.lambda0,
            p.lambda1,
            p.lambda2,
            p.kp_x,
            p.kd_x,
            p.kp_y,
            p.kd_y,
            p.radius,
            p.omega,
            p.yaw,
            p.g,
            p.t0,
        ],
        dtype=np.float64,
    )


def numba_compile(powers: str | None = None):
    """Compile the numba kernel(s) (once per process); returns the numba module.
    ``powers=None`` compiles both variants (``NUMBA_VARIANTS``)."""
    for pw in (powers,) if powers else tuple(NUMBA_VARIANTS.values()):
        if pw not in _numba_kernels:
            numba, kernel = _build_numba(pw)
            out = np.zeros((4, 2, 3))
            kernel(np.full(2, 0.005), np.asarray(paper_params().c2()), _numba_constants(paper_params()), 2, out)
            _numba_kernels[pw] = (numba, kernel)
    return next(iter(_numba_kernels.values()))[0]


def _run_kernel(powers: str, p: Params, alpha_p) -> dict:
    numba_compile(powers)
    kernel = _numba_kernels[powers][1]
    alpha_p = np.ascontiguousarray(np.asarray(alpha_p, dtype=np.float64))
    out = np.zeros((4, alpha_p.shape[0], 3))
    kernel(alpha_p, np.asarray(p.c2(), np.float64), _numba_constants(p), p.n_steps, out)
    return {name: out[i] for i, name in enumerate(METRIC_NAMES)}


def run_numba(p: Params, alpha_p) -> dict:
    """numba ``parallel=True``: ``prange`` over members, compiled scalar code per member."""
    return _run_kernel("pow", p, alpha_p)


def run_numba_explog(p: Params, alpha_p) -> dict:
    """As :func:`run_numba`, with quadjax's float32 fractional powers ``exp(p log x)``."""
    return _run_kernel("explog", p, alpha_p)


def run_numba_cbrt(p: Params, alpha_p) -> dict:
    """As :func:`run_numba`, with quadjax's float64 rule for the thirds and sixths
    (``cbrt(x)²``, ``sqrt(cbrt(x))``; libm's ``cbrt`` here, a vectorised one in quadjax)."""
    return _run_kernel("cbrt", p, alpha_p)
