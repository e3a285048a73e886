"""Navigation drift: the vehicle steers by its estimated pose while its true pose drifts away.

Error model, per run, from a :class:`NavigationConfig` (a named profile, any value overridable):

- an initial position error ``e0 ~ N(0, s0^2 I)``;
- constant biases, drawn once: heading ``b_h ~ N(0, s_h^2)`` and speed scale
  ``b_s ~ N(0, s_s^2)``;
- time-correlated errors, first-order Gauss-Markov processes with stationary standard
  deviations ``q_h``, ``q_s`` and correlation times ``tau_h``, ``tau_s`` (an INS's bias
  instability): ``g_k = phi g_(k-1) + sqrt(1 - phi^2) q w_k``, ``phi = exp(-dt / tau)``, exact for
  the continuous process sampled every ``dt``;
- white velocity noise of density ``s_w``: a random walk in position;
- optionally, absolute position fixes (USBL) every ``fix_interval`` s with error ``s_f``: the
  estimate is reset to the fix, so the error restarts from ``N(0, s_f^2 I)``.

The true heading is the estimated one plus ``b_h + g_h``; each ping's step of length
``v dt`` is flown at ``(1 + b_s + g_s) v`` along the true heading.

The pose covariance is the EKF prediction of the model linearised in the errors, over the state
``(e, b_s, b_h, g_s, g_h)``, propagated in closed form, vectorised over the pings of a chunk (no
per-ping loop): with ``u_k = v dt t(psi_k)`` and ``w_k = v dt n(psi_k)`` (tangent and left
normal), ``A = sum u``, ``B = sum w`` and ``T`` the time since the last fix,

    P_ee = s^2 I + s_w^2 T I + s_s^2 A A^T + s_h^2 B B^T + C_s + C_h,

where ``s`` is ``s0`` before the first fix and ``s_f`` after, and ``C`` is the covariance of a
Gauss-Markov term's displacement ``G_k = sum_j u_j g_j`` (``w`` for the heading), by the exact
recursion ``C_k = C_(k-1) + q^2 (u_k u_k^T + phi (u_k M_(k-1)^T + M_(k-1) u_k^T))`` with
``M_k = phi M_(k-1) + u_k`` (a first-order filter, run with ``scipy.signal.lfilter``). The heading
terms: ``cov(e, psi) = s_h^2 B + q_h^2 M_h`` and ``var(psi) = s_h^2 + q_h^2``. A fix restarts the
sums (the error after it is the fix's, independent of the biases, which a fix does not tell).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from bathyplan.errors import ConfigError
from bathyplan.validation import require_non_negative, require_positive

PROFILES: dict[str, dict[str, float]] = {
    # DVL-aided INS: about 0.1-0.3 % of distance travelled. Navigation-grade INS with a DVL are
    # specified at 0.1 % of distance (CEP50; iXblue PHINS, Kongsberg HAIN); the DVL's scale error
    # is 0.2-0.3 % (Teledyne RDI Pathfinder/Workhorse: +-0.3 % +-2 mm/s), of which a calibration
    # leaves about a third as a constant and the rest wandering over minutes; heading 0.01-0.05
    # deg sec(latitude) for such INS.
    "dvl-ins": {"initial_position_std": 0.1, "heading_bias_std": 0.001,
                "speed_scale_std": 0.001, "velocity_noise_std": 0.005,
                "heading_gm_std": 0.0005, "heading_gm_time": 600.0,
                "speed_gm_std": 0.002, "speed_gm_time": 300.0,
                "fix_interval": 0.0, "fix_std": 0.0},
    # Dead reckoning without a DVL: heading from a magnetic compass/AHRS (0.5-2 deg), speed from
    # propeller revolutions (a few % of speed, drifting with current and trim): a few % of
    # distance travelled (e.g. REMUS-class vehicles without DVL lock).
    "dead-reckoning": {"initial_position_std": 0.5, "heading_bias_std": 0.01,
                       "speed_scale_std": 0.02, "velocity_noise_std": 0.02,
                       "heading_gm_std": 0.01, "heading_gm_time": 120.0,
                       "speed_gm_std": 0.02, "speed_gm_time": 120.0,
                       "fix_interval": 0.0, "fix_std": 0.0},
    # A DVL-aided INS with USBL fixes from the support vessel every 30 s; USBL accuracy is
    # 0.1-0.5 % of slant range (Sonardyne Ranger 2, Kongsberg HiPAP), about 0.5 m at 100-300 m.
    "usbl": {"initial_position_std": 0.5, "heading_bias_std": 0.001,
             "speed_scale_std": 0.001, "velocity_noise_std": 0.005,
             "heading_gm_std": 0.0005, "heading_gm_time": 600.0,
             "speed_gm_std": 0.002, "speed_gm_time": 300.0,
             "fix_interval": 30.0, "fix_std": 0.5},
    # No navigation error at all (tests, and the ideal-navigation bound).
    "none": {"initial_position_std": 0.0, "heading_bias_std": 0.0, "speed_scale_std": 0.0,
             "velocity_noise_std": 0.0, "heading_gm_std": 0.0, "heading_gm_time": 600.0,
             "speed_gm_std": 0.0, "speed_gm_time": 300.0, "fix_interval": 0.0, "fix_std": 0.0},
}
"""Navigation profiles (1-sigma values); any value can be overridden in ``[navigation]``."""

_TIMES = ("heading_gm_time", "speed_gm_time", "fix_interval")


@dataclass(frozen=True)
class NavigationConfig:
    """Navigation error of the vehicle (1-sigma values), from a profile of :data:`PROFILES`.

    Values left at ``None`` come from the profile; given ones override it.

    Attributes:
        initial_position_std: error of the initial position fix in m (per axis).
        heading_bias_std: constant heading bias in rad (0.001 rad = 0.1 % lateral drift).
        speed_scale_std: constant relative speed-scale error (0.001 = 0.1 % along-track drift).
        velocity_noise_std: white velocity noise density in m/s/sqrt(Hz) (a random walk in
            position).
        profile: ``dvl-ins`` (default), ``dead-reckoning``, ``usbl`` or ``none``.
        heading_gm_std, heading_gm_time: time-correlated heading error, rad, and its
            correlation time, s.
        speed_gm_std, speed_gm_time: time-correlated speed-scale error and its correlation
            time, s.
        fix_interval: seconds between absolute position fixes (0: none).
        fix_std: error of a position fix in m (per axis).
    """

    initial_position_std: float | None = None
    heading_bias_std: float | None = None
    speed_scale_std: float | None = None
    velocity_noise_std: float | None = None
    profile: str = "dvl-ins"
    heading_gm_std: float | None = None
    heading_gm_time: float | None = None
    speed_gm_std: float | None = None
    speed_gm_time: float | None = None
    fix_interval: float | None = None
    fix_std: float | None = None

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise ConfigError(f"unknown navigation profile {self.profile!r}; choose one of: "
                              f"{', '.join(PROFILES)}")
        for name, value in PROFILES[self.profile].items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
        require_non_negative(self, *(n for n in PROFILES[self.profile] if n not in _TIMES),
                             "fix_interval")
        require_positive(self, "heading_gm_time", "speed_gm_time")

    @classmethod
    def none(cls) -> NavigationConfig:
        """No navigation error at all."""
        return cls(profile="none")

    def errors(self) -> NavigationErrors:
        """The resolved values (after ``__post_init__`` no value is ``None``)."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(NavigationErrors)}
        missing = [name for name, value in values.items() if value is None]
        if missing:
            raise ConfigError(f"navigation profile {self.profile!r} leaves {missing} unset")
        return NavigationErrors(**{name: float(value) for name, value in values.items()})

    def scaled(self, factor: float) -> NavigationConfig:
        """The same model with every error (not the times) scaled by ``factor``."""
        changes = {f.name: factor * getattr(self, f.name) for f in dataclasses.fields(self)
                   if f.name not in (*_TIMES, "profile")}
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class NavigationErrors:
    """A :class:`NavigationConfig`'s resolved values, all plain floats (see it for units)."""

    initial_position_std: float
    heading_bias_std: float
    speed_scale_std: float
    velocity_noise_std: float
    heading_gm_std: float
    heading_gm_time: float
    speed_gm_std: float
    speed_gm_time: float
    fix_interval: float
    fix_std: float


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
    """Draws one realisation of the navigation error and propagates it, chunk by chunk, along a
    trajectory (see the module docstring).

    Args:
        config: the error sizes.
        speed: the vehicle's speed in m/s.
        rng: the run's random generator (the constants are drawn at construction).
    """

    def __init__(self, config: NavigationConfig, speed: float, rng: np.random.Generator) -> None:
        errors = config.errors()
        self.config = config
        self.errors = errors
        self.speed = float(speed)
        self._rng = rng
        self.offset = rng.normal(0.0, errors.initial_position_std, size=2)  # error at the last fix
        self._base_std = errors.initial_position_std
        self.speed_bias = float(rng.normal(0.0, errors.speed_scale_std))
        self.heading_bias = float(rng.normal(0.0, errors.heading_bias_std))
        self._gm_speed = float(rng.normal(0.0, errors.speed_gm_std))
        self._gm_heading = float(rng.normal(0.0, errors.heading_gm_std))
        self._restart()
        self._time = 0.0  # since the start
        self._next_fix = errors.fix_interval if errors.fix_interval > 0 else math.inf
        self._last_yaw: float | None = None
        self.fixes = 0

    def _restart(self) -> None:
        """Restart the sums since the last fix (or the start)."""
        self._drift = np.zeros(2)  # bias- and Gauss-Markov-driven displacement error
        self._walk = np.zeros(2)  # random-walk part of the error
        self._along = np.zeros(2)  # A = sum u
        self._normal = np.zeros(2)  # B = sum w
        self._m_speed = np.zeros(2)  # M of the speed term (filtered u)
        self._m_heading = np.zeros(2)  # M of the heading term (filtered w)
        self._c_speed = np.zeros((2, 2))
        self._c_heading = np.zeros((2, 2))
        self._elapsed = 0.0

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
        step_len = np.full(n, self.speed * dt)
        if self._last_yaw is None:
            step_len[0] = 0.0
        self._last_yaw = float(yaw[-1])
        times = self._time + np.cumsum(np.where(step_len > 0, dt, 0.0))
        self._time = float(times[-1])
        # A fix at the first ping at or after each fix time: the chunk runs in segments.
        bounds = [0]
        while self._next_fix <= times[-1]:
            k = int(np.searchsorted(times, self._next_fix))
            bounds.append(k)
            self._next_fix += self.errors.fix_interval
        bounds.append(n)
        true = estimated.copy()
        covariance = np.zeros((n, 3, 3))
        for segment, (lo, hi) in enumerate(itertools.pairwise(bounds)):
            if segment > 0:
                self._fix()
            if hi > lo:
                self._segment(step_yaw[lo:hi], step_len[lo:hi], dt, true[lo:hi],
                              covariance[lo:hi])
        return NavigationSample(estimated, true, covariance)

    def _fix(self) -> None:
        """An absolute position fix: the estimate is reset to it."""
        self.fixes += 1
        self.offset = self._rng.normal(0.0, self.errors.fix_std, size=2)
        self._base_std = self.errors.fix_std
        self._restart()

    def _gauss_markov(self, state: float, std: float, tau: float, n: int, dt: float
                      ) -> tuple[np.ndarray, float]:
        """n steps of a Gauss-Markov process from ``state``; returns the values and phi."""
        phi = math.exp(-dt / tau)
        if std == 0.0:
            return np.zeros(n), phi
        shocks = math.sqrt(1.0 - phi**2) * std * self._rng.standard_normal(n)
        values, _ = lfilter([1.0], [1.0, -phi], shocks, zi=[phi * state])
        return values, phi

    def _segment(self, step_yaw: np.ndarray, step_len: np.ndarray, dt: float,
                 true: np.ndarray, covariance: np.ndarray) -> None:
        cfg = self.errors
        n = len(step_len)
        g_s, phi_s = self._gauss_markov(self._gm_speed, cfg.speed_gm_std, cfg.speed_gm_time, n, dt)
        g_h, phi_h = self._gauss_markov(self._gm_heading, cfg.heading_gm_std,
                                        cfg.heading_gm_time, n, dt)
        self._gm_speed, self._gm_heading = float(g_s[-1]), float(g_h[-1])

        tangent = np.stack([np.cos(step_yaw), np.sin(step_yaw)], axis=1)
        normal = np.stack([-np.sin(step_yaw), np.cos(step_yaw)], axis=1)
        heading_error = self.heading_bias + g_h
        true_yaw = step_yaw + heading_error
        speed_factor = (1.0 + self.speed_bias + g_s)[:, None]
        true_step = speed_factor * np.stack([np.cos(true_yaw), np.sin(true_yaw)], 1)
        drift = self._drift + np.cumsum(step_len[:, None] * (true_step - tangent), axis=0)
        noise_std = cfg.velocity_noise_std * np.sqrt(dt) * (step_len > 0)
        walk = self._walk + np.cumsum(self._rng.normal(size=(n, 2)) * noise_std[:, None], axis=0)
        u = step_len[:, None] * tangent
        w = step_len[:, None] * normal
        along = self._along + np.cumsum(u, axis=0)
        across = self._normal + np.cumsum(w, axis=0)
        elapsed = self._elapsed + np.cumsum(np.where(step_len > 0, dt, 0.0))
        c_s, m_s = _gauss_markov_covariance(u, phi_s, cfg.speed_gm_std, self._c_speed,
                                            self._m_speed)
        c_h, m_h = _gauss_markov_covariance(w, phi_h, cfg.heading_gm_std, self._c_heading,
                                            self._m_heading)
        self._drift, self._walk = drift[-1].copy(), walk[-1].copy()
        self._along, self._normal, self._elapsed = along[-1].copy(), across[-1].copy(), elapsed[-1]
        self._c_speed, self._m_speed = c_s[-1].copy(), m_s[-1].copy()
        self._c_heading, self._m_heading = c_h[-1].copy(), m_h[-1].copy()

        true[:, :2] += self.offset + drift + walk
        true[:, 2] += heading_error
        eye = np.eye(2)
        covariance[:, :2, :2] = (
            (self._base_std**2 + cfg.velocity_noise_std**2 * elapsed)[:, None, None] * eye
            + cfg.speed_scale_std**2 * along[:, :, None] * along[:, None, :]
            + cfg.heading_bias_std**2 * across[:, :, None] * across[:, None, :]
            + c_s + c_h)
        covariance[:, :2, 2] = cfg.heading_bias_std**2 * across + cfg.heading_gm_std**2 * m_h
        covariance[:, 2, :2] = covariance[:, :2, 2]
        covariance[:, 2, 2] = cfg.heading_bias_std**2 + cfg.heading_gm_std**2


def _gauss_markov_covariance(u: np.ndarray, phi: float, std: float, c_prev: np.ndarray,
                             m_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Covariance (n, 2, 2) of ``G_k = sum_j u_j g_j`` and the filtered sums M (n, 2), continuing
    from the previous chunk's last values (module docstring)."""
    if std == 0.0:
        return np.zeros((len(u), 2, 2)), np.zeros((len(u), 2))
    m, _ = lfilter([1.0], [1.0, -phi], u, axis=0, zi=(phi * m_prev)[None, :])
    m_before = np.concatenate([m_prev[None, :], m[:-1]], axis=0)
    cross = u[:, :, None] * m_before[:, None, :]
    increment = std**2 * (u[:, :, None] * u[:, None, :] + phi * (cross + cross.transpose(0, 2, 1)))
    return c_prev + np.cumsum(increment, axis=0), m
