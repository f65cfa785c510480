"""Unscented Kalman filter with a variable-length, gated measurement (paper III-C).

State s = [x, y, vx, vy] on the ground in odom (the baseline adds the neck
height h). Constant-velocity motion (eq. 4),

    s_{t+1} = F s_t,  F = [[I, dt I], [0, I]],

with the white-acceleration process noise of filterpy's
``Q_discrete_white_noise`` (block form, symmetric by construction)

    Q = sigma_a^2 [[dt^4/4 I, dt^3/2 I], [dt^3/2 I, dt^2 I]].

The motion model is linear, so the unscented transform of it is exact: the
prediction uses the closed form x = F x, P = F P F^T + Q (the same numbers as
filterpy's ``UnscentedKalmanFilter.predict`` at a ninth of the cost). Note that
P is propagated about the *new* mean (the public code centred it on the old one).

The update is where the non-linearity is: the measurement (eq. 5) is the stack
of the pixels g(X_j) of whatever cues are visible this frame, so its length
changes from frame to frame. Sigma points come from filterpy's
``MerweScaledSigmaPoints``; the caller maps them through the (vectorised)
measurement function; filterpy's ``unscented_transform`` gives the predicted
measurement z_hat and its covariance S = sum_i Wc_i (Z_i - z_hat)(Z_i - z_hat)^T + R,
and the cross covariance P_xz = sum_i Wc_i (X_i - x)(Z_i - z_hat)^T.

Each cue (a 2-D pixel block, or a scalar such as the box width) is gated on its
own: d^2 = nu_b^T S_bb^-1 nu_b against the chi-square quantile of its dimension.
Cues failing the gate are *rejected*, not fused; the Kalman update uses the
accepted rows only, K = P_xz,a S_a^-1, x += K nu_a, P -= K S_a K^T. P is kept
symmetric positive definite (symmetrised each step, eigenvalues floored if
round-off ever makes it indefinite).
"""

from __future__ import annotations

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import MerweScaledSigmaPoints, unscented_transform
from scipy.stats import chi2

_EIG_FLOOR = 1e-9


def make_F(dt: float) -> np.ndarray:
    """Constant-velocity transition for [x, y, vx, vy] (eq. 4)."""
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    return F


def make_Q(dt: float, accel_std: float) -> np.ndarray:
    """White-acceleration process noise, block form ordered [x, y, vx, vy]."""
    return Q_discrete_white_noise(dim=2, dt=dt, var=accel_std**2, block_size=2, order_by_dim=False)


def make_spd(P: np.ndarray, check: bool = True) -> np.ndarray:
    """Symmetrise; floor eigenvalues if P lost positive definiteness.

    With ``check=False`` only the symmetrisation and a diagonal test are done; the
    Cholesky factorisation of the next sigma-point step is then the full test
    (:meth:`GatedUKF.sigma_points` repairs P if it fails), which saves one factorisation.
    """
    P = 0.5 * (P + P.T)
    if np.all(np.diag(P) > 0):
        if not check:
            return P
        try:
            np.linalg.cholesky(P)
            return P
        except np.linalg.LinAlgError:
            pass
    return spd_repair(P)


def spd_repair(P: np.ndarray) -> np.ndarray:
    """Nearest symmetric matrix with eigenvalues floored at a tiny positive value."""
    w, V = np.linalg.eigh(0.5 * (P + P.T))
    w = np.maximum(w, _EIG_FLOOR)
    return (V * w) @ V.T


def merwe_lambda(points: MerweScaledSigmaPoints) -> float:
    """lambda = alpha^2 (n + kappa) - n of filterpy's Merwe sigma points."""
    return points.alpha ** 2 * (points.n + points.kappa) - points.n


def _cholesky_upper(A: np.ndarray) -> np.ndarray:
    """Upper Cholesky factors of a stack of matrices (LAPACK potrf 'U', as scipy's ``cholesky``)."""
    try:
        return np.linalg.cholesky(A, upper=True)
    except TypeError:  # numpy < 2.0: the lower factor's transpose (equal up to round-off)
        return np.linalg.cholesky(A).swapaxes(-1, -2)


def batch_sigma_points(X: np.ndarray, P: np.ndarray, points: MerweScaledSigmaPoints) -> np.ndarray | None:
    """Merwe sigma points of T filters at once, (T, 2n+1, n): x, x + sqrt((n+lambda) P)_k, x - ...

    The same points as ``points.sigma_points`` (filterpy takes the rows of the upper
    Cholesky factor U, computed here by the same LAPACK routine, so bit for bit
    with numpy >= 2).
    Returns ``None`` if some P is not positive definite (the caller repairs it).
    """
    n = points.n
    try:
        U = _cholesky_upper((n + merwe_lambda(points)) * P)
    except np.linalg.LinAlgError:
        return None
    return np.concatenate([X[:, None, :], X[:, None, :] + U, X[:, None, :] - U], axis=1)


class GateTable:
    """Chi-square gate thresholds by dimension for one gate probability."""

    def __init__(self, prob: float):
        self.prob = prob
        self.thr = {k: float(chi2.ppf(prob, k)) for k in range(1, 12)}

    def __call__(self, dof: int) -> float:
        return self.thr[dof] if dof in self.thr else float(chi2.ppf(self.prob, dof))


class GatedUKF:
    """One person's UKF: state x (n,), covariance P (n, n)."""

    def __init__(self, x: np.ndarray, P: np.ndarray, points: MerweScaledSigmaPoints):
        self.x = np.asarray(x, dtype=float).copy()
        self.P = make_spd(np.asarray(P, dtype=float))
        self.points = points
        self.Wm = points.Wm
        self.Wc = points.Wc

    def predict_linear(self, F: np.ndarray, Q: np.ndarray) -> None:
        self.x = F @ self.x
        self.P = make_spd(F @ self.P @ F.T + Q)

    def sigma_points(self) -> np.ndarray:
        """(2n+1, n) Merwe scaled sigma points of the current (x, P)."""
        try:
            return self.points.sigma_points(self.x, self.P)
        except np.linalg.LinAlgError:
            self.P = spd_repair(self.P)
            return self.points.sigma_points(self.x, self.P)

    def innovation(self, sigmas: np.ndarray, zsig: np.ndarray, R: np.ndarray):
        """Unscented transform of the measurement sigma points: (z_hat, S, P_xz)."""
        zhat, S = unscented_transform(zsig, self.Wm, self.Wc, R)
        Pxz = ((sigmas - self.x).T * self.Wc) @ (zsig - zhat)
        return zhat, S, Pxz

    def update(
        self, z: np.ndarray, sigmas: np.ndarray, zsig: np.ndarray, R: np.ndarray,
        n_pairs: int, gate_pair: float, gate_scalar: float,
    ) -> np.ndarray:
        """Gated update with a variable-length measurement.

        Rows 0..2*n_pairs-1 of z are n_pairs pixel cues (u, v); the remaining rows
        are scalar cues. Returns the accepted mask over cues (n_pairs + n_scalars,).
        """
        zhat, S, Pxz = self.innovation(sigmas, zsig, R)
        nu = z - zhat
        m = len(z)
        n_scalar = m - 2 * n_pairs
        acc = np.empty(n_pairs + n_scalar, dtype=bool)
        if n_pairs:
            i0 = np.arange(0, 2 * n_pairs, 2)
            a, b, d = S[i0, i0], S[i0, i0 + 1], S[i0 + 1, i0 + 1]
            n0, n1 = nu[i0], nu[i0 + 1]
            d2 = (d * n0 * n0 - 2.0 * b * n0 * n1 + a * n1 * n1) / (a * d - b * b)
            acc[:n_pairs] = d2 <= gate_pair
        if n_scalar:
            js = np.arange(2 * n_pairs, m)
            acc[n_pairs:] = nu[js] ** 2 / S[js, js] <= gate_scalar
        if not acc.any():
            return acc
        if acc.all():
            rows = slice(None)
            Sa, Pa, nua = S, Pxz, nu
        else:
            rows = np.concatenate([np.repeat(np.flatnonzero(acc[:n_pairs]) * 2, 2) + np.tile([0, 1], int(acc[:n_pairs].sum())),
                                   2 * n_pairs + np.flatnonzero(acc[n_pairs:])]).astype(int)
            Sa, Pa, nua = S[np.ix_(rows, rows)], Pxz[:, rows], nu[rows]
        K = np.linalg.solve(Sa, Pa.T).T  # S symmetric: K = P_xz S^-1
        self.x = self.x + K @ nua
        self.P = make_spd(self.P - K @ Sa @ K.T, check=False)
        return acc
