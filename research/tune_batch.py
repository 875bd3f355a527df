"""Vectorised closed-loop simulation of many swing-up candidates at once (tuning helper).

The swing-up law and the switch conditions are taken from the model file through
:func:`modelgen.control.laws.control_laws` with the swing-up *gains left symbolic*, so a
candidate is one row of gain values; the plant is the model's own equations (lambdified, numpy
over the batch), integrated with RK4 at ``substeps`` per controller period, the controller
being the same state machine as the generated C (balance, coast, swing-up; saturation after
every law).

Used by ``research/tune_pendubot.py`` to scan thousands of candidates cheaply; the winners
are then checked with the real generated C controller (``modelgen.sim.simulate``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from modelgen.control.laws import control_laws
from modelgen.dynamics.numeric import lambdify, wrap_angle
from modelgen.model.sym import symbol

ANGLE_TOL, VELOCITY_TOL, HOLD = 0.05, 0.1, 3.0


def _vec(args, exprs):
    """Lambdify each expression alone, broadcasting constants to the batch."""
    fs = [lambdify(args, e) for e in exprs]

    def f(*a):
        n = np.shape(a[0][0])
        return [np.broadcast_to(np.asarray(g(*a), dtype=float), n) for g in fs]
    return f


class Batch:
    """``Batch(built, gain_names)``; ``run(G, x0, duration)`` over gain rows ``G``.

    For a ``collocated_pfl_pd`` model the first three gain names stand for the law's kp, kd and
    target (plain numbers in the file), so that they are tunable. ``balance_when`` and
    ``coast_when``, if given, are ``f(laws) -> sympy condition`` (over the states and the gain
    symbols, e.g. ``cost < c``) replacing the file's switch.
    """

    def __init__(self, built, gain_names, position_tol=None, balance_when=None, coast_when=None):
        spec, dm, de = built.spec, built.derived, built.design
        sw = spec.control.swingup
        free = {k: v for k, v in sw.gains.items() if k not in gain_names}
        spec2 = dataclasses.replace(
            spec, control=dataclasses.replace(spec.control,
                                              swingup=dataclasses.replace(sw, gains=free)))
        self.gain_syms = [symbol(g) for g in gain_names]
        laws = control_laws(spec2, dm, de)
        self.laws = laws
        # the laws keep their named constants as symbols: the gains not searched as their values
        if sw.law == "collocated_pfl_pd":
            su = [self._pfl(spec2, dm, sw)]
        else:
            su = [laws.numeric(e) for e in laws.swingup]
        x = list(dm.states)
        args = [x, *self.gain_syms]
        self.f_su = _vec(args, su)
        bw = laws.numeric(laws.balance_when if balance_when is None else balance_when(laws))
        cw = laws.numeric(laws.coast_when if coast_when is None else coast_when(laws))
        self.f_bal = lambdify(args, bw) if bw is not None else None
        self.f_coast = lambdify(args, cw) if cw is not None else None
        num = dm.numeric
        self.nq, self.nx, self.nu = dm.nq, dm.nx, dm.nu
        self.fM = _vec([x], list(num(dm.M)))
        self.fh = _vec([x], list(num(dm.h)))
        self.fB = _vec([x], list(num(dm.B)))
        self.fz = _vec([x, list(dm.u)], list(num(dm.zdot))) if len(dm.z) else None
        idx = {s: i for i, s in enumerate(dm.states)}
        self.iq = [idx[s] for s in dm.q]
        self.iqd = [idx[s] for s in dm.qd]
        self.iz = [idx[s] for s in dm.z]
        self.per = np.array(laws.periodic)
        self.tol = np.full(self.nq, ANGLE_TOL)
        for i, t in (position_tol or {}).items():
            self.tol[self.iq.index(i)] = t
        self.dt = spec.control.sample_time

    def _pfl(self, spec, dm, sw):
        a = spec.coordinates.index(sw.coordinate)
        rest = [i for i in range(dm.nq) if i != a]
        M, h, B = dm.numeric(dm.M), dm.numeric(dm.h), dm.numeric(dm.B)
        Mrr, Mar = M.extract(rest, rest), M.extract([a], rest)
        beta = M[a, a] - (Mar * Mrr.inv() * Mar.T)[0]
        alpha = -h[a] + (Mar * Mrr.inv() * h.extract(rest, [0]))[0]
        kp, kd, tg = self.gain_syms[:3]
        v = kp * (tg - dm.q[a]) - kd * dm.qd[a]
        return (beta * v - alpha) / B[a, 0]

    def deriv(self, X, U):
        n = X.shape[1]
        M = np.array(self.fM(X)).T.reshape(n, self.nq, self.nq)
        h = np.array(self.fh(X)).T.reshape(n, self.nq)
        B = np.array(self.fB(X)).T.reshape(n, self.nq, self.nu)
        rhs = np.einsum("nij,jn->ni", B, U) - h
        qdd = np.linalg.solve(M, rhs[..., None])[..., 0]
        D = np.empty_like(X)
        D[self.iq] = X[self.iqd]
        D[self.iqd] = qdd.T
        if self.fz is not None:
            D[self.iz] = np.array(self.fz(X, U))
        return D

    def run(self, G, x0, duration, substeps=1, cart=None, trace=False):
        """Simulate every gain row of ``G`` (N, ngains). Returns a dict of per-row arrays:
        settle (s, nan if never), umax, cartmax (|x| of state ``cart`` if given)."""
        G = np.atleast_2d(np.asarray(G, dtype=float))
        n = G.shape[0]
        gains = [G[:, j] for j in range(G.shape[1])]
        X = np.repeat(np.asarray(x0, float)[:, None], n, axis=1)
        L = self.laws
        lo, hi = L.u_min[:, None], L.u_max[:, None]
        steps = int(round(duration / self.dt)) + 1
        need = int(round(HOLD / self.dt))
        last_bad = np.full(n, -1)
        umax = np.zeros(n)
        cartmax = np.zeros(n)
        alive = np.ones(n, bool)
        h = self.dt / substeps
        tr = []
        for k in range(steps):
            fin = np.all(np.isfinite(X), axis=0)
            alive &= fin
            X[:, ~fin] = 0.0
            bal = np.broadcast_to(np.asarray(self.f_bal(X, *gains), bool), n) \
                if self.f_bal is not None else np.ones(n, bool)
            coast = np.broadcast_to(np.asarray(self.f_coast(X, *gains), bool), n) \
                if self.f_coast is not None else np.zeros(n, bool)
            dx = X - L.x_eq[:, None]
            dx[self.per] = wrap_angle(dx[self.per])
            ub = L.u_eq[:, None] - L.K @ dx
            us = np.array(self.f_su(X, *gains))
            U = np.where(bal, ub, np.where(coast, 0.0, us))
            U = np.clip(U, lo, hi)
            if trace:
                mode0 = 2 if bal[0] else (1 if coast[0] else 0)
                tr.append((X[:, 0].copy(), U[:, 0].copy(), mode0))
            umax = np.maximum(umax, np.abs(U).max(axis=0))
            if cart is not None:
                cartmax = np.maximum(cartmax, np.abs(X[cart]))
            ok = bal.copy()
            eq = dx[self.iq]
            ok &= np.all(np.abs(eq) <= self.tol[:, None], axis=0)
            ok &= np.all(np.abs(X[self.iqd]) < VELOCITY_TOL, axis=0)
            last_bad = np.where(ok, last_bad, k)
            if k == steps - 1:
                break
            for _ in range(substeps):
                k1 = self.deriv(X, U)
                k2 = self.deriv(X + 0.5 * h * k1, U)
                k3 = self.deriv(X + 0.5 * h * k2, U)
                k4 = self.deriv(X + h * k3, U)
                X = X + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        start = last_bad + 1
        settle = np.where((steps - start >= need) & alive, start * self.dt, np.nan)
        out = {"settle": settle, "umax": umax, "cartmax": cartmax, "alive": alive}
        if trace:
            out["trace"] = tr
        return out
