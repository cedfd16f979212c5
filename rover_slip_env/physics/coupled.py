"""The kinematically coupled quasi-static rover model (``RoverSim(model="coupled")``).

In the EDRES chain (:mod:`.stepper`) the forces come from the statics of the weight alone,
the slips from the forces and the platform velocity from averaging hub velocities: a wheel's
rate only stretches time. Here the rover is one rigid body whose wheels turn at their rates
and the soil's forces follow from the kinematics (the forward law
:func:`.wheel_forward.wheel_forces`); the body moves at the twist where those forces balance
the weight. Full derivation, symbols and the energy balance: ``docs/coupled-model.md``.

Symbols (per rover; i the wheel, SI units)
-------------------------------------------
G centre of mass; ``(b_x, b_y, n_z)`` the body axes from the placement (b_x forward, b_y
left, n_z the normal of the least-squares hub plane = the terrain's tangent plane on
uniform ground); ``p_i`` contact point relative to G [m]; ``(n_i, t_i, l_i)`` the wheel's
contact frame (normal, longitudinal, lateral); ``R`` wheel radius [m]; ``omega_i`` wheel
rate [rad/s]; ``M g`` weight [N]; ``L`` the largest horizontal hub distance from the body
reference [m] (only scales the moment equations).

Unknowns ``q`` (12 per rover)
-----------------------------
* the planar twist ``x = (v_x, v_y, omega_z)``: ``V = v_x b_x + v_y b_y`` [m/s] at G and
  ``Omega = omega_z n_z`` [rad/s]. The out-of-plane motion (normal velocity, roll and pitch
  rates) is not solved: the rover is placed anew on the DEM at every sub-step, as in EDRES;
* three multipliers ``lambda`` [N] of the minimum-norm normal loads (below);
* the six wheel rates ``omega_i`` (equal to the commands unless a motor limit binds).

Equations
---------
1. Kinematics: the rigid-body velocity at each contact point ``u_i = V + Omega x p_i``,
   ``v_t = u_i . t_i``, ``v_l = u_i . l_i`` (and ``v_n = u_i . n_i``, non-zero only where a
   contact normal is tilted against the body normal, e.g. at a step edge). On planar
   ground ``p_i`` and the hub differ along ``n_i = n_z``, so this is the hub's velocity.
2. Forward wheel-soil law per loaded wheel: ``(Ft_i, Fl_i, tau_i) = wheel_forces(Fn_i, v_t,
   v_l, R omega_i; v_eps)``: shear from the slip, compaction resistance ``R_r`` opposing
   the hub's motion over the ground, lateral bulldozing ``R_b`` smooth in ``v_l``, axle
   torque ``tau_i = R Ft_shear_i`` (see :mod:`.wheel_forward`). Each wheel runs the law its
   soil selects (``soil.law``; the stress law's forces, torque and sinkage:
   :mod:`.wong_reece`), through the one dispatch in :func:`.wheel_forward.wheel_forces`.
3. Normal loads, minimum norm: ``Fn = G^T lambda`` over the loaded wheels, ``G`` the 3 x 6
   block of the equilibrium matrix (:func:`.statics.equilibrium_matrix`) for the Fn columns
   and the out-of-plane rows (force along n_z, moments about b_x and b_y). Given the shear
   forces, this is the Moore-Penrose solution of the out-of-plane equilibrium, as in the
   EDRES statics; the lift-off active set (drop the most negative Fn, solve again) is the
   one of :func:`.statics.solve_contact_forces`, which also gives the initial set.
4. Equilibrium (6 rows, the in-plane ones being the force along b_x, b_y and the moment
   about n_z): ``sum_i (f_i, p_i x f_i) = (0, 0, M g, 0, 0, 0)``,
   ``f_i = Fn_i n_i + Ft_i t_i + Fl_i l_i``.
5. Motors: torque limit ``tau_max(omega) = min(tau_stall (1 - |omega| / omega_0),
   P / |omega|)`` (:class:`.rover.Rover` fields ``motor_stall_torque``,
   ``motor_no_load_speed``, ``motor_power``; absent: unlimited). With ``c`` the command,
   ``a = (|c| - sign(c) omega) / omega_ref >= 0`` (the wheel is at most as fast as
   commanded) and ``m = (tau_max(omega) - sign(c) tau) / tau_ref >= 0`` (the motor can give
   the torque), ``a m = 0``: a wheel follows its command unless the soil demands more torque
   than the motor has, and then turns slower. Solved as the smoothed Fischer-Burmeister
   equation ``a + m - sqrt(a^2 + m^2 + eps^2) = 0`` (``eps = 1e-9``; an unlimited margin
   counts as ``m = 1000``). Braking torques are not limited (the motors hold any wheel the
   soil drives); a wheel commanded to 0 is held at rest.

Solution: damped Newton (Levenberg-Marquardt, Marquardt scaling) on the 12 residuals,
scaled by ``M g`` (moments by ``M g L``). The Jacobian is analytic in the kinematics and the
loads and uses forward differences of the wheel law in its four per-wheel inputs (one
stacked call), computed only at accepted steps. Warm start: the rover's solution of its
previous evaluation, with the new commanded rates; under a changed command, its twist or the
rover at rest (twist 0, same loads and rates), whichever leaves the smaller residual
(``rest_start``: a warm twist of another command sits across the kinks of the compaction and
bulldozing saturations and Newton crawls back over them); cold start: the EDRES twist and
loads (:meth:`.stepper.RoverSim` runs the EDRES chain for it); a row that
does not converge is solved again from rest (twist 0, the weight's loads, the commanded
rates). Converged: every scaled residual below ``NEWTON_TOL``; one undamped Newton step then
polishes the converged rows to rounding, so a row's solution does not depend on the path
(batched == looped to ~1e-13). Only the rows still iterating are evaluated.

Where no equilibrium exists (the demand is beyond what the saturated soil can give: a slope
steeper than the rover can hold, an edge the wheels cannot push over), Newton ends on a
least-squares point with an unbalanced force (best residual above ``LIMIT_TOL`` M g). Rule
(documented departure: the quasi-static model has no inertia to accelerate): the rover
slides at the sliding speed ``a`` (``slide_speed``, the paper's f_s(-1, 0) = a, docs/physics.md), with no yaw
rate, along the unbalanced in-plane force of the rover held at rest (twist 0, loads and
wheel rates solved: a direction that does not depend on where Newton gave up; a stall where
that force is below ``LIMIT_TOL`` M g); loads and wheel rates are then solved at the slide
twist, the forces reported are those of that motion (they do not balance), and
``traction_limited`` is set. It is also set where an equilibrium exists but
the rover is stalled within the regularisation: every turning loaded wheel's hub is slower
than ``v_eps``. This happens between the demand ``F(1) - R_r`` per wheel (where EDRES
stalls) and ``F(1)``: a wheel spinning in place pays no compaction resistance, so the
rover creeps at less than ``v_eps`` with its wheels at ``sigma`` just below 1.

Energy balance (identity of the equilibrium; tested): with ``P_motor = sum tau_i omega_i``,
``P_motor = D_slip + D_compaction + D_bulldozing + dE_pot/dt + P_normal``, where
``D_slip = sum tau omega - Ft_shear v_t - Fl_shear v_l`` (first-order law: ``tau = R Ft_shear``,
so this is ``Ft_shear (R omega - v_t) - Fl_shear v_l``), ``D_compaction = sum (Ft_shear - Ft)
v_t`` (first order: ``R_r sat(v_t / v_eps) v_t``), ``D_bulldozing = sum (Fl_shear - Fl) v_l``
(first order: ``R_b sat(v_l/v_eps) v_l``); the stress law's meanings of these fields:
:class:`.wong_reece.WongReeceWheelForces`,
``dE_pot/dt = M g V . z_world``, ``P_normal = -sum Fn_i v_n`` (work against tilted contact
normals; 0 on planar ground). See :func:`energy_terms`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._kernels import cross
from .soil import _BATCH_FIELDS, SoilBatch
from .wheel_forward import WheelForces, wheel_forces

__all__ = [
    "NEWTON_TOL",
    "MotorLimits",
    "CoupledSolution",
    "motor_torque_limit",
    "solve_coupled",
    "energy_terms",
    "SinkingMotion",
    "sinking_motion",
]

#: Convergence tolerance of the damped Newton: largest residual / (M g). The undamped polish
#: step after it takes a converged row to rounding (~1e-16; FlatTraction-v1 under random
#: commands: the polished residuals' maximum 2e-15 at 1e-10 as at 1e-12, 8 % fewer iterations)
NEWTON_TOL = 1e-10
#: Residual / (M g) above which the rover counts as traction-limited (no equilibrium).
LIMIT_TOL = 1e-6
#: Smoothing of the Fischer-Burmeister complementarity [-].
FB_EPS = 1e-9
#: Largest Newton (LM) iterations per pass of the lift-off active set.
MAX_ITER = 60
_FD_V = 1e-8  # m/s, forward-difference step in v_t, v_l and R omega
_FD_F = 1e-7  # fraction of M g / 6, forward-difference step in Fn


@dataclass(frozen=True)
class MotorLimits:
    """Per-rover wheel-motor limits (arrays (N,); inf: unlimited)."""

    stall_torque: np.ndarray  # N m
    no_load_speed: np.ndarray  # rad/s
    power: np.ndarray  # W


def motor_torque_limit(omega, stall_torque, no_load_speed, power):
    """``tau_max(omega) = min(tau_stall max(1 - |omega| / omega_0, 0), P / |omega|)`` [N m] and
    its derivative in omega (broadcast; inf parameters mean unlimited)."""
    w = np.abs(np.asarray(omega, dtype=float))
    sg = np.sign(omega)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # tiny |omega|: P / omega^2
        frac = np.where(np.isinf(no_load_speed), 0.0, w / no_load_speed)
        lin = np.where(np.isinf(stall_torque), np.inf, stall_torque * np.maximum(1.0 - frac, 0.0))
        dlin = np.where(
            np.isinf(stall_torque) | np.isinf(no_load_speed) | (frac >= 1.0),
            0.0,
            -stall_torque * sg / no_load_speed,
        )
        pw = np.where(np.isinf(power), np.inf, np.where(w > 0, power / np.where(w > 0, w, 1.0), np.inf))
        dpw = np.where(np.isinf(pw), 0.0, -power * sg / np.where(w > 0, w, 1.0) ** 2)
    use_lin = lin <= pw
    return np.where(use_lin, lin, pw), np.where(use_lin, dlin, dpw)


@dataclass(frozen=True)
class CoupledSolution:
    """Result of :func:`solve_coupled` (leading axis N)."""

    q: np.ndarray  # (N, 12) unknowns: v_x, v_y [m/s], omega_z [rad/s], lambda (3) [N], omega (6) [rad/s]
    twist: np.ndarray  # (N, 6) V at G [m/s], Omega [rad/s], world frame
    forces: np.ndarray  # (N, 6, 3) N, (Fn, Ft, Fl) per wheel (Ft, Fl net of R_r, R_b)
    loaded: np.ndarray  # (N, 6) bool, the lift-off active set
    wheels: WheelForces  # (N, 6) the forward law at the solution
    omega: np.ndarray  # (N, 6) rad/s, wheel rates (the commands unless a motor limit binds)
    v_contact: np.ndarray  # (N, 6, 3) m/s, (v_n, v_t, v_l) of the contact points
    residual: np.ndarray  # (N,) largest |residual| / (M g) (equilibrium and motors)
    converged: np.ndarray  # (N,) bool
    traction_limited: np.ndarray  # (N,) bool, no equilibrium (slide-back rule applied) or stalled
    iterations: np.ndarray  # (N,) int, Newton (LM) iterations, all passes together
    motor_limited: np.ndarray  # (N, 6) bool, wheel slower than its command (by > 1e-9 rel)
    rest_started: np.ndarray  # (N,) bool, started from rest under a changed command (rest_start)


class _Ctx:
    """Per-evaluation constants (rows of the batch)."""

    def __init__(self, pl, soil, R, b, g, mass, omega_cmd, motors, v_eps, w_ref, dig_in=None, kappa=0.0):
        self.soil, self.R, self.b, self.g = soil, R, b, g  # R, b, g: (N, 1)
        self.dig_in = dig_in  # (N, 6) m or None (the static law)
        self.kappa = float(kappa)
        self.v_eps = float(v_eps)
        rot = pl.rotation
        self.bx, self.by, self.nz = rot[..., 0], rot[..., 1], rot[..., 2]  # (N, 3)
        self.p = pl.contacts - pl.com[:, None]  # (N, 6, 3)
        fr = pl.frames
        self.n, self.t, self.l = fr[..., 0, :], fr[..., 1, :], fr[..., 2, :]  # (N, 6, 3)
        self.mg = mass * g[:, 0]  # (N,)
        hub_r = np.linalg.norm((pl.hubs - pl.origin[:, None])[..., :2], axis=-1)
        self.L = np.maximum(np.max(hub_r, axis=-1), 1e-3)  # (N,)
        # velocity of the contact points per unit of (v_x, v_y, omega_z): (N, 6, 3 xyz, 3 unknowns)
        nzp = cross(self.nz[:, None, :], self.p)
        self.U = np.stack(
            [
                np.broadcast_to(self.bx[:, None], self.p.shape),
                np.broadcast_to(self.by[:, None], self.p.shape),
                nzp,
            ],
            -1,
        )
        self.Kt = np.einsum("nwx,nwxk->nwk", self.t, self.U)  # (N, 6, 3)
        self.Kl = np.einsum("nwx,nwxk->nwk", self.l, self.U)
        self.Kn = np.einsum("nwx,nwxk->nwk", self.n, self.U)
        # out-of-plane rows of the Fn columns: force . n_z, moment . b_x / L, moment . b_y / L
        pn = cross(self.p, self.n)  # (N, 6, 3)
        self.G = np.stack(
            [
                np.einsum("nwx,nx->nw", self.n, self.nz),
                np.einsum("nwx,nx->nw", pn, self.bx) / self.L[:, None],
                np.einsum("nwx,nx->nw", pn, self.by) / self.L[:, None],
            ],
            1,
        )  # (N, 3, 6)
        self.cmd = np.asarray(omega_cmd, dtype=float)
        self.sc = np.sign(self.cmd)
        self.motors = motors
        self.w_ref = w_ref  # (N,) rad/s
        self.tau_ref = R[:, 0] * self.mg / 6.0  # (N,) N m
        self.hF = _FD_F * self.mg / 6.0  # (N,)

    def take(self, rows) -> _Ctx:
        """The context of the rows ``rows`` only."""
        new = object.__new__(_Ctx)
        for k, v in self.__dict__.items():
            if isinstance(v, np.ndarray):
                v = v[rows]
            elif isinstance(v, MotorLimits):
                v = MotorLimits(v.stall_torque[rows], v.no_load_speed[rows], v.power[rows])
            elif isinstance(v, SoilBatch):
                v = SoilBatch(
                    **{p: getattr(v, p)[rows] if getattr(v, p).ndim else getattr(v, p) for p in _BATCH_FIELDS}
                )
            setattr(new, k, v)
        return new


def _evaluate(ctx: _Ctx, q, active, jac=True):
    """Residual (N, 12), optionally its Jacobian (N, 12, 12), and the per-wheel quantities."""
    N = q.shape[0]
    x, lam, om = q[:, :3], q[:, 3:6], q[:, 6:]
    vt = np.einsum("nwk,nk->nw", ctx.Kt, x)
    vl = np.einsum("nwk,nk->nw", ctx.Kl, x)
    act = active.astype(float)
    Fn = np.einsum("nrw,nr->nw", ctx.G, lam) * act
    held = ctx.cmd == 0
    rim = ctx.R * np.where(held, 0.0, om)  # a wheel commanded to 0 is held exactly at rest
    if jac:
        hF = ctx.hF[:, None]
        stack = lambda a, k, h: np.stack([a + (h if j == k else 0.0) for j in range(5)])  # noqa: E731
        Fs = stack(Fn, 1, hF)
        vts = stack(vt, 2, _FD_V)
        vls = stack(vl, 3, _FD_V)
        rims = stack(rim, 4, _FD_V)
        Fs = np.where(active, Fs, 0.0)
        dig = dict(dig_in=ctx.dig_in, compaction_fraction=ctx.kappa)
        base = wheel_forces(ctx.soil, ctx.R, ctx.b, Fs[0], vts[0], vls[0], rims[0], ctx.g, ctx.v_eps, **dig)
        # the four perturbed evaluations start the stress law's sinkage solve at the base
        # sinkage (about half its load-integral evaluations; the first-order law ignores it)
        pert = wheel_forces(
            ctx.soil,
            ctx.R,
            ctx.b,
            Fs[1:],
            vts[1:],
            vls[1:],
            rims[1:],
            ctx.g,
            ctx.v_eps,
            sinkage_guess=base.sinkage,
            **dig,
        )
        Ft_all, Fl_all, tau_all = (
            np.concatenate([getattr(base, k)[None], getattr(pert, k)]) for k in ("Ft", "Fl", "torque")
        )
        Ft, Fl, tau = base.Ft, base.Fl, base.torque
        steps = [None, hF, _FD_V, _FD_V, _FD_V]

        def d(a, k):
            return (a[k] - a[0]) / steps[k]
    else:
        base = wheel_forces(
            ctx.soil, ctx.R, ctx.b, np.where(active, Fn, 0.0), vt, vl, rim, ctx.g, ctx.v_eps,
            dig_in=ctx.dig_in, compaction_fraction=ctx.kappa,
        )
        Ft, Fl, tau = base.Ft, base.Fl, base.torque
    f = Fn[..., None] * ctx.n + Ft[..., None] * ctx.t + Fl[..., None] * ctx.l  # (N, 6, 3)
    F = f.sum(1)
    M = cross(ctx.p, f).sum(1)
    F[:, 2] -= ctx.mg
    mg, L = ctx.mg[:, None], ctx.L[:, None]

    def rows(Fv, Mv):
        """Project (force, moment) to the 6 scaled residual rows (in-plane first)."""
        sF, sM = _bc(mg, Fv), _bc(mg * L, Fv)
        return np.stack(
            [
                np.einsum("n...x,nx->n...", Fv, ctx.bx) / sF,
                np.einsum("n...x,nx->n...", Fv, ctx.by) / sF,
                np.einsum("n...x,nx->n...", Mv, ctx.nz) / sM,
                np.einsum("n...x,nx->n...", Fv, ctx.nz) / sF,
                np.einsum("n...x,nx->n...", Mv, ctx.bx) / sM,
                np.einsum("n...x,nx->n...", Mv, ctx.by) / sM,
            ],
            1,
        )

    r_eq = rows(F, M)  # (N, 6)
    # motors
    tlim, dtlim = motor_torque_limit(
        om, ctx.motors.stall_torque[:, None], ctx.motors.no_load_speed[:, None], ctx.motors.power[:, None]
    )
    wr, tr = ctx.w_ref[:, None], ctx.tau_ref[:, None]
    a = (np.abs(ctx.cmd) - ctx.sc * om) / wr
    with np.errstate(invalid="ignore"):
        m_raw = (tlim - ctx.sc * tau) / tr
    m = np.minimum(np.where(np.isnan(m_raw), 1e3, m_raw), 1e3)
    rho = np.sqrt(a * a + m * m + FB_EPS**2)
    s = a + m
    with np.errstate(invalid="ignore", divide="ignore"):
        fb = np.where(s > 0, (2 * a * m - FB_EPS**2) / np.where(s > 0, s + rho, 1.0), s - rho)
    r_m = np.where(held, om / wr, fb)
    r = np.concatenate([r_eq, r_m], -1)
    out = dict(Fn=Fn, vt=vt, vl=vl, f=f, wheels=base, F=F, M=M, tau=tau)
    if not jac:
        return r, None, out
    dFt = [None] + [d(Ft_all, k) for k in range(1, 5)]
    dFl = [None] + [d(Fl_all, k) for k in range(1, 5)]
    dtau = [None] + [d(tau_all, k) for k in range(1, 5)]
    J = np.zeros((N, 12, 12))
    # d f_i / d x : (N, 6, 3 xyz, 3)
    dFt_dx = dFt[2][..., None] * ctx.Kt + dFt[3][..., None] * ctx.Kl
    dFl_dx = dFl[2][..., None] * ctx.Kt + dFl[3][..., None] * ctx.Kl
    df_dx = ctx.t[..., None] * dFt_dx[..., None, :] + ctx.l[..., None] * dFl_dx[..., None, :]
    # d f_i / d lambda: (n_i + t_i dFt/dFn + l_i dFl/dFn) G[:, i] act_i
    dir_n = ctx.n + dFt[1][..., None] * ctx.t + dFl[1][..., None] * ctx.l  # (N, 6, 3)
    Gw = np.swapaxes(ctx.G, 1, 2) * act[..., None]  # (N, 6, 3)
    df_dl = dir_n[..., None] * Gw[..., None, :]  # (N, 6, 3, 3)
    # d f_i / d omega_i (N, 6, 3)
    df_dw = (ctx.t * dFt[4][..., None] + ctx.l * dFl[4][..., None]) * ctx.R[..., None]

    def wrench_cols(df):  # df (N, 6, 3 xyz, K) -> rows (N, 6, K)
        Fv = np.moveaxis(df.sum(1), -1, 1)  # (N, K, 3)
        Mv = cross(ctx.p[..., None, :], np.moveaxis(df, -1, -2)).sum(1)  # (N, K, 3)
        return rows(Fv, Mv)  # (N, 6, K)

    J[:, :6, 0:3] = wrench_cols(df_dx)
    J[:, :6, 3:6] = wrench_cols(df_dl)
    # each omega_i only moves wheel i: (N, 6 rows, 6 wheels)
    Mw = cross(ctx.p, df_dw)  # (N, 6, 3)
    J[:, :6, 6:] = rows(df_dw, Mw)
    # motor rows
    with np.errstate(invalid="ignore", divide="ignore"):
        da = 1.0 - a / rho
        dm = np.where(m_raw < 1e3, 1.0 - m / rho, 0.0)
    dtau_dx = dtau[2][..., None] * ctx.Kt + dtau[3][..., None] * ctx.Kl  # (N, 6, 3)
    dtau_dl = dtau[1][..., None] * Gw  # (N, 6, 3)
    coef = np.where(held, 0.0, dm * (-ctx.sc) / tr)  # (N, 6)
    J[:, 6:, 0:3] = coef[..., None] * dtau_dx
    J[:, 6:, 3:6] = coef[..., None] * dtau_dl
    dom = np.where(
        held,
        1.0 / wr,
        da * (-ctx.sc / wr)
        + np.where(held, 0.0, dm / tr) * (np.nan_to_num(dtlim) - ctx.sc * dtau[4] * ctx.R),
    )
    J[:, 6:, 6:] = dom[..., None] * np.eye(6)
    return r, J, out


def _bc(a, like):
    """(N, 1) scale broadcast against an array (N, ..., 3) reduced to (N, ...)."""
    return a.reshape(a.shape[:1] + (1,) * (like.ndim - 2))


_ALL = np.ones(12, dtype=bool)


def _lm(ctx, q, r, J, out, active, todo, iters, free=_ALL, rsel=_ALL):
    """Levenberg-Marquardt with backtracking on the rows ``todo``; only those rows are
    evaluated (each row's iteration is its own: a row never depends on its batch mates).
    ``free`` selects the unknowns it moves and ``rsel`` the residuals it drives to 0 (all;
    the slide-back rule fixes the twist and solves the loads and wheel rates only).
    Updates and returns ``q, r, J, out, iters``."""
    cs, rsl = np.flatnonzero(free), np.flatnonzero(rsel)
    N = q.shape[0]
    q, r, J, iters = q.copy(), r.copy(), J.copy(), iters.copy()
    out = {k: _copy(v) for k, v in out.items()}
    merit = np.sum(r[:, rsl] ** 2, -1)
    mu = np.full(N, 1e-8)
    alpha = np.ones(N)
    todo = todo & ~(np.max(np.abs(r[:, rsl]), -1) <= NEWTON_TOL)
    vmax = ctx.w_ref * ctx.R[:, 0] + 10.0 * ctx.v_eps  # largest twist change per step [m/s]
    stall = np.zeros(N, dtype=np.int64)
    rows_prev, sub = None, None
    for _ in range(MAX_ITER):
        rows = np.flatnonzero(todo)
        if len(rows) == 0:
            break
        if rows_prev is None or not np.array_equal(rows, rows_prev):
            sub = ctx if len(rows) == N else ctx.take(rows)
            rows_prev = rows
        Js, rs = J[rows][:, rsl][:, :, cs], r[rows][:, rsl]
        JtJ = np.swapaxes(Js, 1, 2) @ Js
        diag = np.einsum("nii->ni", JtJ)
        D = diag + 1e-12 * np.max(diag, -1, keepdims=True) + 1e-300
        A = JtJ + (mu[rows, None] * D)[..., None] * np.eye(len(cs))
        g = np.einsum("nij,ni->nj", Js, rs)
        dq = np.zeros((len(rows), 12))
        dq[:, cs] = -np.linalg.solve(A, g[..., None])[..., 0]
        # keep a step within a bounded velocity change
        sp = np.maximum(np.linalg.norm(dq[:, :2], axis=-1), np.abs(dq[:, 2]) * sub.L)
        dq = dq * np.minimum(1.0, vmax[rows] / np.maximum(sp, 1e-300))[:, None] * alpha[rows, None]
        qt = q[rows] + dq
        rt, _, _ = _evaluate(sub, qt, active[rows], jac=False)  # the Jacobian only where a step is taken
        mt = np.sum(rt[:, rsl] ** 2, -1)
        ok = np.isfinite(mt) & (mt < merit[rows])
        tiny = ok & (mt > merit[rows] * (1.0 - 1e-6))  # accepted, but no real progress
        iters[rows] += 1
        acc = rows[ok]
        if len(acc):
            _, Jt, outt = _evaluate(sub if len(acc) == len(rows) else sub.take(ok), qt[ok], active[acc])
            q[acc], r[acc], J[acc], merit[acc] = qt[ok], rt[ok], Jt, mt[ok]
            every = np.ones(len(acc), dtype=bool)
            for k in out:
                out[k] = _set_rows(out[k], acc, outt[k], every)
        # accepted: a fuller Newton step next; rejected: backtrack (halve) and damp more
        mu[rows] = np.where(ok, np.maximum(mu[rows] / 4.0, 1e-12), mu[rows] * 2.0)
        alpha[rows] = np.where(ok, np.minimum(alpha[rows] * 2.0, 1.0), alpha[rows] * 0.5)
        stall[rows] = np.where(ok & ~tiny, 0, stall[rows] + 1)
        conv = np.max(np.abs(r[:, rsl]), -1) <= NEWTON_TOL
        # converged, or no progress possible any more (a least-squares minimum: no equilibrium)
        todo = todo & ~conv & (stall < 20)
    return q, r, J, out, iters


def _copy(a):
    if isinstance(a, np.ndarray):
        return a.copy()
    return type(a)(**{k: _copy(getattr(a, k)) for k in a.__dataclass_fields__})


def _set_rows(full, rows, part, ok):
    """``full`` with its rows ``rows`` set to ``part[ok]`` (arrays in place; dataclasses rebuilt)."""
    if isinstance(full, np.ndarray):
        full[rows] = part[ok]
        return full
    return type(full)(
        **{k: _set_rows(getattr(full, k), rows, getattr(part, k), ok) for k in full.__dataclass_fields__}
    )


def _where_rows(ok, a, b):
    if isinstance(a, np.ndarray):
        return np.where(ok.reshape(ok.shape + (1,) * (a.ndim - 1)), a, b)
    return type(a)(**{k: _where_rows(ok, getattr(a, k), getattr(b, k)) for k in a.__dataclass_fields__})


def solve_coupled(
    pl,
    soil,
    R,
    b,
    g,
    mass,
    omega_cmd,
    motors: MotorLimits,
    v_eps,
    w_ref,
    q0,
    active0,
    slide_speed,
    Fn0=None,
    dig_in=None,
    compaction_fraction=0.0,
    rest_start=None,
) -> CoupledSolution:
    """Solve the coupled model for every row; see the module docstring.

    ``pl`` a :class:`.stepper.Placement` (N rows); ``soil`` SoilBatch (N, 6); ``R``, ``b``,
    ``g`` (N, 1); ``mass`` (N,) kg; ``omega_cmd`` (N, 6) rad/s; ``w_ref`` (N,) rad/s (the
    motors' scale, the max wheel rate); ``q0`` (N, 12) the start; ``active0`` (N, 6) bool
    the initial lift-off set; ``slide_speed`` [m/s] the slide-back speed; ``Fn0`` (N, 6)
    the weight's statics loads: a row that does not converge from ``q0`` is solved again
    from rest (twist 0, the multipliers that best fit ``Fn0``, the commanded rates).
    ``dig_in`` (N, 6) [m] the wheels' dig-in state and ``compaction_fraction`` its part that
    counts as compacted rut (:mod:`.sinkage_state`; None: the static law). ``rest_start``
    (N,) bool: rows whose command changed since the solution ``q0`` came from; each starts
    from ``q0`` or from ``q0`` with the twist set to 0 (the rover at rest), whichever leaves
    the smaller residual (under random commands this halves the iterations of the first
    evaluation, 11.2 -> 5.6 on FlatTraction-v1; under a command held or nudged by <= 5 %
    the warm twist wins and is kept).
    """
    ctx = _Ctx(pl, soil, R, b, g, mass, omega_cmd, motors, v_eps, w_ref, dig_in, compaction_fraction)
    N = q0.shape[0]
    active = active0.copy()
    q = q0.copy()
    rested = np.zeros(N, dtype=bool)
    if rest_start is not None and np.any(rest_start):
        # a new command: the warm twist, or the rover at rest, whichever leaves the smaller residual
        rows = np.flatnonzero(rest_start)
        sub = ctx.take(rows)
        q_rest = q[rows].copy()
        q_rest[:, :3] = 0.0
        r_warm = _evaluate(sub, q[rows], active[rows], jac=False)[0]
        r_rest = _evaluate(sub, q_rest, active[rows], jac=False)[0]
        use = ~(np.sum(r_warm**2, -1) <= np.sum(r_rest**2, -1))  # (a non-finite warm residual: rest)
        q[rows[use]] = q_rest[use]
        rested[rows[use]] = True
    iters = np.zeros(N, dtype=np.int64)
    todo = np.ones(N, dtype=bool)
    r, J, out = _evaluate(ctx, q, active)
    for _ in range(7):
        q, r, J, out, iters = _lm(ctx, q, r, J, out, active, todo, iters)
        Fn = out["Fn"]
        fn = np.where(active, Fn, np.inf)
        worst = np.argmin(fn, -1)
        pulls = np.take_along_axis(fn, worst[:, None], -1)[:, 0] < -1e-9 * ctx.mg
        # lift-off only from a converged solution (an unconverged iterate's loads mean nothing)
        solved = np.max(np.abs(r), -1) <= LIMIT_TOL
        todo = pulls & todo & solved
        if not todo.any():
            break
        drop = np.zeros_like(active)
        np.put_along_axis(drop, worst[:, None], True, -1)
        active = active & ~(drop & todo[:, None])
        rows = np.flatnonzero(todo)
        rr, Jr, outr = _evaluate(ctx.take(rows), q[rows], active[rows])
        r[rows], J[rows] = rr, Jr
        ok = np.ones(len(rows), dtype=bool)
        out = {k: _set_rows(out[k], rows, outr[k], ok) for k in out}
    res = np.max(np.abs(r), -1)
    if Fn0 is not None and np.any(res > LIMIT_TOL):
        # second start, from rest (a warm start on a saturated plateau can lead Newton astray)
        bad = np.flatnonzero(res > LIMIT_TOL)
        sub = ctx.take(bad)
        qb = np.zeros((len(bad), 12))
        qb[:, 3:6] = fit_multipliers(sub.G, Fn0[bad], active0[bad])
        qb[:, 6:] = sub.cmd
        ab = active0[bad].copy()
        itb = np.zeros(len(bad), dtype=np.int64)
        rb_, Jb, outb = _evaluate(sub, qb, ab)
        qb, rb_, Jb, outb, itb = _lm(sub, qb, rb_, Jb, outb, ab, np.ones(len(bad), bool), itb)
        better = np.max(np.abs(rb_), -1) < res[bad]
        rows = bad[better]
        q[rows], r[rows], J[rows], active[rows] = qb[better], rb_[better], Jb[better], ab[better]
        out = {k: _set_rows(_copy(out[k]), rows, outb[k], better) for k in out}
        iters = iters.copy()
        iters[bad] += itb
        res = np.max(np.abs(r), -1)
    # one more (undamped) Newton step on the converged rows: the residual drops from the
    # tolerance to rounding, so the solution no longer depends on the path that reached it
    # (a row of a batch equals its own N = 1 solve to rounding)
    pol = np.flatnonzero(res <= 1e-9)
    if len(pol):
        sub = ctx.take(pol)
        Jp, rp = J[pol], r[pol]
        JtJ = np.swapaxes(Jp, 1, 2) @ Jp
        diag = np.einsum("nii->ni", JtJ)
        A = JtJ + (1e-14 * diag + 1e-300)[..., None] * np.eye(12)
        dq = -np.linalg.solve(A, np.einsum("nij,ni->nj", Jp, rp)[..., None])[..., 0]
        qt = q[pol] + dq
        rt, _, outt = _evaluate(sub, qt, active[pol], jac=False)  # (nothing reads its Jacobian)
        ok = np.max(np.abs(rt), -1) <= res[pol]
        rows = pol[ok]
        q[rows], r[rows] = qt[ok], rt[ok]
        out = {k: _set_rows(_copy(out[k]), rows, outt[k], ok) for k in out}
        res = np.max(np.abs(r), -1)
    converged = res <= NEWTON_TOL
    limited = res > LIMIT_TOL
    # slide-back rule where no equilibrium exists: the direction is that of the unbalanced
    # in-plane force of the rover held at rest (twist 0; loads and wheel rates solved), so it
    # does not depend on where Newton gave up; then the loads and rates at the slide twist
    q_out = q.copy()
    lim_rows = np.flatnonzero(limited)
    if len(lim_rows):
        sub = ctx.take(lim_rows)
        ql = q[lim_rows].copy()
        ql[:, :3] = 0.0
        active = active.copy()
        active[lim_rows] = active0[lim_rows]  # the weight's lift-off set
        act = active[lim_rows]
        fix_x = np.arange(12) >= 3
        it_l = iters[lim_rows]
        for stage in range(2):
            rl, Jl, outl = _evaluate(sub, ql, act)
            ql, rl, Jl, outl, it_l = _lm(
                sub, ql, rl, Jl, outl, act, np.ones(len(lim_rows), bool), it_l, fix_x, fix_x
            )
            if stage == 0:
                F = outl["F"]
                Fin = F - np.einsum("nx,nx->n", F, sub.nz)[:, None] * sub.nz
                fmag = np.linalg.norm(Fin, axis=-1)
                dirn = np.where(
                    (fmag > LIMIT_TOL * sub.mg)[:, None], Fin / np.maximum(fmag, 1e-300)[:, None], 0.0
                )
                ql[:, 0] = slide_speed * np.einsum("nx,nx->n", dirn, sub.bx)
                ql[:, 1] = slide_speed * np.einsum("nx,nx->n", dirn, sub.by)
        q_out[lim_rows] = ql
        iters = iters.copy()
        iters[lim_rows] = it_l
        ok = np.ones(len(lim_rows), dtype=bool)
        out = {k: _set_rows(_copy(out[k]), lim_rows, outl[k], ok) for k in out}
    x = q_out[:, :3]
    V = x[:, :1] * ctx.bx + x[:, 1:2] * ctx.by
    Om = x[:, 2:3] * ctx.nz
    wf = out["wheels"]
    vn = np.einsum("nwk,nk->nw", ctx.Kn, x)
    forces = np.stack([out["Fn"], wf.Ft, wf.Fl], -1) * active[..., None]
    om = np.where(ctx.cmd == 0, 0.0, q_out[:, 6:])
    q_out[:, 6:] = om
    # stalled within the regularisation: every loaded wheel that turns (|R omega| > v_eps)
    # has its hub slower than v_eps (the equilibrium exists only because compaction
    # resistance fades below v_eps: the rover creeps, wheels spinning)
    turning = active & (np.abs(ctx.R * om) > ctx.v_eps)
    slow = np.abs(out["vt"]) < ctx.v_eps
    stalled = turning.any(-1) & np.all(~turning | slow, -1)
    limited = limited | stalled
    mlim = np.abs(om - ctx.cmd) > 1e-9 * np.maximum(np.abs(ctx.cmd), 1e-300)
    return CoupledSolution(
        q=q_out,
        twist=np.concatenate([V, Om], -1),
        forces=forces,
        loaded=active,
        wheels=wf,
        omega=om,
        v_contact=np.stack([vn, out["vt"], out["vl"]], -1),
        residual=res,
        converged=converged,
        traction_limited=limited,
        iterations=iters,
        motor_limited=mlim & ~(ctx.cmd == 0),
        rest_started=rested,
    )


def fit_multipliers(G, Fn, active):
    """The multipliers ``lambda`` (N, 3) whose minimum-norm loads ``G^T lambda`` best fit
    ``Fn`` (N, 6) over the ``active`` wheels (least squares)."""
    Gm = G * active[:, None, :]
    GG = Gm @ np.swapaxes(Gm, 1, 2)
    GG = GG + 1e-12 * np.trace(GG, axis1=1, axis2=2)[:, None, None] * np.eye(3)
    return np.linalg.solve(GG, (Gm @ Fn[..., None]))[..., 0]


@dataclass(frozen=True)
class SinkingMotion:
    """The body's out-of-plane motion from the wheels' dig-in rates (:func:`sinking_motion`)."""

    rate: np.ndarray  # (N, 6) m/s, de/dt of each wheel (positive sinking, vertical)
    normal_rate: np.ndarray  # (N, 6) m/s, de/dt n_z: the contact point's sinking speed along -n_i
    velocity: np.ndarray  # (N, 3) m/s, velocity of G (along the body normal n_z)
    omega: np.ndarray  # (N, 3) rad/s, roll and pitch rate (about b_x, b_y)
    contact_velocity: np.ndarray  # (N, 6, 3) m/s, the rigid motion at the contact points
    tangential_velocity: np.ndarray  # (N, 6, 2) m/s, its components along t_i and l_i


def sinking_motion(pl, loaded, rate) -> SinkingMotion:
    """The rigid out-of-plane motion (velocity along n_z, rates about b_x and b_y) whose
    contact-point normal velocities best fit, over the loaded wheels (least squares), those of
    the contacts sinking vertically at ``rate`` [m/s] (N, 6): ``-rate_i (n_i . z)``.

    It is the motion the placement gives the rover when the dig-in grows at ``rate`` (on planar
    ground the placement's least-squares hub plane is this fit). Energy: the minimum-norm loads
    ``Fn = G^T lambda`` lie in the span of the fit, so the fit's residual does no work and
    ``sum Fn (n . u) = -sum Fn rate n_z`` exactly; with the equilibrium, ``M g V_G . z + sum Fn
    rate n_z - sum (Ft t + Fl l) . u = 0`` (the ``potential``, ``sinkage`` and
    ``sinking_shear`` parts of :func:`energy_terms`)."""
    rot = pl.rotation
    bx, by, nz = rot[..., 0], rot[..., 1], rot[..., 2]
    p = pl.contacts - pl.com[:, None]
    n = pl.frames[..., 0, :]
    U = np.stack(
        [np.broadcast_to(nz[:, None], p.shape), cross(bx[:, None], p), cross(by[:, None], p)], -1
    )  # (N, 6, 3 xyz, 3 unknowns)
    A = np.einsum("nwx,nwxk->nwk", n, U) * loaded[..., None]
    normal_rate = np.asarray(rate, dtype=float) * n[..., 2] * loaded
    AtA = np.swapaxes(A, 1, 2) @ A
    AtA = AtA + 1e-12 * np.trace(AtA, axis1=1, axis2=2)[:, None, None] * np.eye(3) + 1e-300 * np.eye(3)
    w = np.linalg.solve(AtA, np.einsum("nwk,nw->nk", A, -normal_rate)[..., None])[..., 0]
    V = w[:, :1] * nz
    Om = w[:, 1:2] * bx + w[:, 2:3] * by
    u = V[:, None] + cross(Om[:, None], p)
    tl = np.einsum("nwcx,nwx->nwc", pl.frames[..., 1:, :], u)
    return SinkingMotion(np.asarray(rate, float) * loaded, normal_rate, V, Om, u, tl)


def energy_terms(
    sol: CoupledSolution, mass, g, radius, v_eps, sinking: SinkingMotion | None = None
) -> dict[str, np.ndarray]:
    """The power balance of a solution [W] per rover (N,): ``motor`` = sum tau omega and the
    terms that must add up to it, ``slip``, ``compaction``, ``bulldozing``, ``potential``,
    ``normal`` (module docstring). The terms add up to ``motor`` exactly when
    ``sum_i (Ft v_t + Fl v_l + Fn v_n) = M g V . z_world`` (the rigid-body power of the contact
    forces balances the weight's: the equilibrium), for either wheel-soil law; ``radius`` and
    ``v_eps`` are no longer needed (kept for the callers).

    ``sinking`` (:func:`sinking_motion` of the wheels' dig-in rates): the rover's vertical
    motion from the dig-in adds its weight's power to ``potential`` (``M g V_G . z``, negative
    while sinking) and two terms, ``sinkage = sum Fn n_z de/dt`` (the work of the loads sinking
    into the soil, >= 0 while digging in) and ``sinking_shear = -sum (Ft t + Fl l) . u`` (the
    contact shear's work on that motion; 0 on level ground with equal rates)."""
    w = sol.wheels
    vn, vt, vl = sol.v_contact[..., 0], sol.v_contact[..., 1], sol.v_contact[..., 2]
    ld = sol.loaded
    out = {
        "motor": np.sum(w.torque * sol.omega * ld, -1),
        # law-independent forms (wheel_forward / WongReeceWheelForces): first order, torque =
        # R Ft_shear, Ft_shear - Ft = R_r sat(v_t / v_eps), Fl_shear - Fl = R_b sat(v_l / v_eps);
        # stress law, torque = R^2 b int tau_t, Ft_shear - Ft = d R_r, Fl_shear - Fl = side wall
        "slip": np.sum((w.torque * sol.omega - w.Ft_shear * vt - w.Fl_shear * vl) * ld, -1),
        "compaction": np.sum((w.Ft_shear - w.Ft) * vt * ld, -1),
        "bulldozing": np.sum((w.Fl_shear - w.Fl) * vl * ld, -1),
        "potential": np.asarray(mass, dtype=float) * np.asarray(g, dtype=float) * sol.twist[:, 2],
        "normal": -np.sum(sol.forces[..., 0] * vn, -1),
    }
    if sinking is not None:
        Fn, Ft, Fl = sol.forces[..., 0], sol.forces[..., 1], sol.forces[..., 2]
        mg = np.asarray(mass, float) * np.asarray(g, float)
        out["potential"] = out["potential"] + mg * sinking.velocity[:, 2]
        out["sinkage"] = np.sum(Fn * sinking.normal_rate * ld, -1)
        tu, lu = sinking.tangential_velocity[..., 0], sinking.tangential_velocity[..., 1]
        out["sinking_shear"] = -np.sum((Ft * tu + Fl * lu) * ld, -1)
    return out
