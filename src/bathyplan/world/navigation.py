"""Navigation drift: the vehicle steers by its estimated pose while its true pose drifts away.

Dead-reckoning error model (a DVL-aided INS without position fixes), with constants drawn once
per run from the :class:`~bathyplan.config.NavigationConfig`:

- an initial position error ``e0 ~ N(0, s0^2 I)``,
- a heading bias ``b_h ~ N(0, s_h^2)``: the true heading is the estimated one plus ``b_h``,
- a speed-scale bias ``b_s ~ N(0, s_s^2)``: the true speed is ``(1 + b_s) v``,
- white velocity noise of density ``s_w``: a random walk in position.

The true position is ``p_true = p_est + e`` with ``e_k = e0 + sum_j [(1+b_s) v dt t(psi_j + b_h)
- v dt t(psi_j)] + W_k``, where ``t(psi)`` is the unit vector of heading ``psi``.

The pose covariance is the EKF prediction of the linearised model over the state
``(e_x, e_y, b_s, b_h)``. The model is linear in the constants, so the prediction has a closed form
that costs O(1) per ping: with ``A = sum v dt t(psi)`` and ``B = sum v dt n(psi)``
(``n`` the left normal),

    P_ee = s0^2 I + s_s^2 A A^T + s_h^2 B B^T + s_w^2 t I,   cov(e, psi) = s_h^2 B,   var(psi) = s_h^2.

This is what an EKF's prediction step gives with ``F = [[I, v dt t, v dt n], [0, I]]`` and
``Q = diag(s_w^2 dt, s_w^2 dt, 0, 0)``, without looping over pings.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bathyplan.config import NavigationConfig


@dataclass
class NavigationSample:
    """Navigation at a run of ping times.

    Attributes:
        estimated: (n, 3) estimated poses [x, y, yaw] (what the vehicle believes and steers by).
        true: (n, 3) true poses.
        covariance: (n, 3, 3) covariance of the pose error (e_x, e_y, heading).
    """

    estimated: np.ndarray
    true: np.ndarray
    covariance: np.ndarray


class DriftSimulator:
    """Draws one realisation of the drift and propagates it, chunk by chunk, along a trajectory.

    Args:
        config: the drift sizes.
        speed: the vehicle's speed in m/s.
        rng: the run's random generator (the constants are drawn at construction).
    """

    def __init__(self, config: NavigationConfig, speed: float, rng: np.random.Generator) -> None:
        self.config = config
        self.speed = float(speed)
        self._rng = rng
        self.initial_error = rng.normal(0.0, config.initial_position_std, size=2)
        self.speed_bias = float(rng.normal(0.0, config.speed_scale_std))
        self.heading_bias = float(rng.normal(0.0, config.heading_bias_std))
        self._drift = np.zeros(2)  # sum of the bias-driven displacement errors so far
        self._walk = np.zeros(2)  # random-walk part of the error
        self._along = np.zeros(2)  # A = sum v dt t(psi)
        self._normal = np.zeros(2)  # B = sum v dt n(psi)
        self._elapsed = 0.0
        self._last_yaw: float | None = None

    def propagate(self, estimated: np.ndarray, dt: float) -> NavigationSample:
        """True poses and covariances at the next ``n`` ping times.

        Args:
            estimated: (n, 3) estimated poses at consecutive ping times ``dt`` apart, continuing
                the poses of the previous call.
            dt: seconds between pings.
        """
        estimated = np.asarray(estimated, dtype=np.float64)
        n = estimated.shape[0]
        yaw = estimated[:, 2]
        # Each step from the previous ping to this one moves along the previous ping's heading.
        step_yaw = np.concatenate([[yaw[0] if self._last_yaw is None else self._last_yaw],
                                   yaw[:-1]])
        if self._last_yaw is None:
            step_len = np.concatenate([[0.0], np.full(n - 1, self.speed * dt)])
        else:
            step_len = np.full(n, self.speed * dt)
        self._last_yaw = float(yaw[-1])

        tangent = np.stack([np.cos(step_yaw), np.sin(step_yaw)], axis=1)
        normal = np.stack([-np.sin(step_yaw), np.cos(step_yaw)], axis=1)
        true_yaw = step_yaw + self.heading_bias
        true_step = (1.0 + self.speed_bias) * np.stack([np.cos(true_yaw), np.sin(true_yaw)], 1)
        drift = self._drift + np.cumsum(step_len[:, None] * (true_step - tangent), axis=0)
        noise_std = self.config.velocity_noise_std * np.sqrt(dt) * (step_len > 0)
        walk = self._walk + np.cumsum(self._rng.normal(size=(n, 2)) * noise_std[:, None], axis=0)
        along = self._along + np.cumsum(step_len[:, None] * tangent, axis=0)
        across = self._normal + np.cumsum(step_len[:, None] * normal, axis=0)
        elapsed = self._elapsed + np.cumsum(np.where(step_len > 0, dt, 0.0))
        self._drift, self._walk = drift[-1].copy(), walk[-1].copy()
        self._along, self._normal, self._elapsed = along[-1].copy(), across[-1].copy(), elapsed[-1]

        error = self.initial_error + drift + walk
        true = estimated.copy()
        true[:, :2] += error
        true[:, 2] += self.heading_bias
        return NavigationSample(estimated, true, self._covariance(along, across, elapsed))

    def _covariance(self, along: np.ndarray, across: np.ndarray, elapsed: np.ndarray) -> np.ndarray:
        cfg = self.config
        n = along.shape[0]
        cov = np.zeros((n, 3, 3))
        eye = np.eye(2)
        cov[:, :2, :2] = (
            (cfg.initial_position_std**2 + cfg.velocity_noise_std**2 * elapsed)[:, None, None] * eye
            + cfg.speed_scale_std**2 * along[:, :, None] * along[:, None, :]
            + cfg.heading_bias_std**2 * across[:, :, None] * across[:, None, :]
        )
        cov[:, :2, 2] = cfg.heading_bias_std**2 * across
        cov[:, 2, :2] = cov[:, :2, 2]
        cov[:, 2, 2] = cfg.heading_bias_std**2
        return cov
