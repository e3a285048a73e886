"""A frozen sparse-GP posterior: fast prediction, joint posteriors for BoTorch, and conditioning.

A :class:`SparsePosterior` is the SVGP map at one moment: inducing points Z, kernel
hyperparameters and the whitened variational distribution q(v) = N(m, S S^T) with u = L v,
K_uu = L L^T. Planners work on it; it never trains.

Prediction uses ``mean = c + K_xu alpha`` and ``var = k + diag(K_xu A K_ux)`` with
``alpha = L^-T m`` and ``A = L^-T (S S^T - I) L^-1``: GPyTorch's whitened ``VariationalStrategy``
posterior, rearranged so a batch costs two matrix products instead of a triangular solve against
every point.

Units. The map standardises elevations by its depth prior (``(z - output_mean) / output_scale``),
so the mean of unseen seabed is ``constant`` and its prior standard deviation is
``sqrt(outputscale)``. Planners work in *relative* units (:meth:`SparsePosterior.predict_relative`,
:meth:`SparsePosterior.joint_relative`): the anomaly ``(mu - constant) / prior_std`` and
``sigma / prior_std``, in which unseen seabed has mean 0 and sigma 1, whatever the seabed, the
chart or the learned output scale. UCB = anomaly + sqrt(beta) sigma then ranks unsurveyed seabed
(about sqrt(beta)) above surveyed seabed (a few units at most) at every point of a survey.

Conditioning (:meth:`SparsePosterior.condition`) adds observations y at X with Gaussian noise
s^2 by the closed-form optimal update of q for a Gaussian likelihood, the same as one natural-
gradient step of size 1. With ``B = K_xu L^-T`` (the whitened projection),

    P_new = (S S^T)^-1 + B^T B / s^2,   m_new = P_new^-1 ((S S^T)^-1 m + B^T (y - c) / s^2),

which is exact Bayesian updating of the inducing values under the SVGP's likelihood bound, at
the cost of a few m x m factorisations (milliseconds), instead of retraining an SVGP with many
SGD steps (the paper's 10.7 s for q maps).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import numpy as np
import torch

_SQRT5 = math.sqrt(5.0)


def matern52(x: torch.Tensor, z: torch.Tensor, lengthscale: float, outputscale: float
             ) -> torch.Tensor:
    """Scaled Matérn-5/2 kernel, (..., n, 2) x (..., m, 2) -> (..., n, m); GPyTorch's formula.

    The distance is computed with a floor under the square root so that gradients stay finite
    when two points coincide (``torch.cdist`` gives NaN gradients there).
    """
    sq = ((x.unsqueeze(-2) - z.unsqueeze(-3)) ** 2).sum(-1)
    r = torch.sqrt(sq.clamp_min(1e-20)) * (_SQRT5 / lengthscale)
    return outputscale * (1.0 + r + r * r / 3.0) * torch.exp(-r)


def matern52_predictive(x: torch.Tensor, z: torch.Tensor, lengthscale: float,
                        outputscale: float) -> torch.Tensor:
    """:func:`matern52` for prediction (no gradients): the squared distance from one matrix
    product instead of an (n, m, 2) difference tensor, and in-place arithmetic; about 3x faster
    on 65,536 x 250 points, equal to rounding (coordinates are normalised to the unit box)."""
    with torch.no_grad():
        sq = (x * x).sum(-1, keepdim=True) + (z * z).sum(-1) - 2.0 * (x @ z.mT)
        r = sq.clamp_min_(0.0).sqrt_().mul_(_SQRT5 / lengthscale)
        decay = torch.exp(-r)
        return r.mul(r).div_(3.0).add_(r).add_(1.0).mul_(decay).mul_(outputscale)


class PointSet:
    """Local points predicted again and again by posteriors that differ only in q(v): the
    conditioned maps of a planner's tree keep the inducing points and the kernel, so the kernel
    rows K_xu (two thirds of a prediction's cost on a grid) are the same for all of them.

    Args:
        x, y: local coordinates, m (any matching shapes; predictions take their shape).
    """

    def __init__(self, x: np.ndarray, y: np.ndarray) -> None:
        self.x, self.y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        self._inducing: torch.Tensor | None = None
        self._key: tuple = ()
        self._rows: list[torch.Tensor] = []

    def rows(self, posterior: SparsePosterior) -> list[torch.Tensor]:
        """The kernel rows against ``posterior``'s inducing points, per prediction batch (the
        batches :meth:`SparsePosterior._predict` takes, so the products round the same)."""
        # The inducing tensor by identity (a posterior clones it from the map, and this holds
        # it, so it cannot be another's); the kernel and the frame by value.
        key = (posterior.lengthscale, posterior.outputscale, posterior.batch, posterior.scale,
               tuple(np.asarray(posterior.origin, np.float64)))
        if self._inducing is not posterior.inducing or self._key != key:
            self._rows = list(posterior.kernel_rows(posterior.normalise(self.x, self.y)))
            self._inducing, self._key = posterior.inducing, key
        return self._rows


class _JointPosterior(torch.autograd.Function):
    """Joint posterior mean and covariance at normalised points, with a closed-form backward.

    ``mean = c + K_xu alpha`` and ``cov = K_xx + K_xu A K_ux`` (A symmetric), the Matérn-5/2
    kernel ``k(r) = s (1 + r + r^2/3) exp(-r)``, ``r = sqrt(5) d / l``, whose gradient in x is
    ``-(5 s / (3 l^2)) (1 + r) exp(-r) (x - z)``: finite where two points coincide, with no
    floor under the distance. Autograd through :func:`matern52` records about twenty operations
    per call on tensors of a few hundred elements, so BoTorch's optimiser spends most of an
    evaluation in their overhead; this backward is five.

    Forward: x (..., q, 2), z (m, 2), alpha (m,), A (m, m) -> mean (..., q), cov (..., q, q).
    A stack of N posteriors (:class:`PosteriorStack`) passes alpha (N, m), A (N, m, m) and
    ``which`` (b,), each row's posterior, for a (b, q, 2) batch. Only x gets a gradient.
    """

    @staticmethod
    def forward(ctx, x, z, alpha, a, lengthscale, outputscale, constant,  # type: ignore[override]
                which=None):
        diff_xu = x.unsqueeze(-2) - z  # (..., q, m, 2)
        diff_xx = x.unsqueeze(-2) - x.unsqueeze(-3)  # (..., q, q, 2)
        k_xu, w_xu = _matern52_and_slope(diff_xu, lengthscale, outputscale)
        k_xx, w_xx = _matern52_and_slope(diff_xx, lengthscale, outputscale)
        if which is None:
            ka, alpha_rows = k_xu @ a, alpha
            mean = k_xu @ alpha
        else:
            ka = _products_by_posterior(k_xu, a, which)
            # Per-row weights as (b, 1, m), so the backward's product broadcasts as the
            # shared one's.
            alpha_rows = alpha[which].unsqueeze(-2)
            mean = (k_xu * alpha_rows).sum(-1)
        ctx.save_for_backward(diff_xu, diff_xx, w_xu, w_xx, ka, alpha_rows)
        return constant + mean, k_xx + ka @ k_xu.mT

    @staticmethod
    def backward(ctx, grad_mean, grad_cov):  # type: ignore[override]
        diff_xu, diff_xx, w_xu, w_xx, ka, alpha = ctx.saved_tensors
        sym = grad_cov + grad_cov.mT
        grad_k = grad_mean.unsqueeze(-1) * alpha + sym @ ka  # (..., q, m)
        grad_x = ((grad_k * w_xu).unsqueeze(-1) * diff_xu).sum(-2)
        grad_x = grad_x + ((sym * w_xx).unsqueeze(-1) * diff_xx).sum(-2)
        return grad_x, None, None, None, None, None, None, None


def _products_by_posterior(k_xu: torch.Tensor, a: torch.Tensor, which: torch.Tensor
                           ) -> torch.Tensor:
    """``K_xu A_which`` for a batch (b, q, m) whose rows each have their posterior's A among
    (N, m, m): one product per run of rows on the same posterior. Gathering A row by row
    (b copies of an (m, m) matrix) cost as much as the products themselves."""
    q, m = k_xu.shape[-2:]
    posteriors, counts = torch.unique_consecutive(which, return_counts=True)
    parts, start = [], 0
    for k, count in zip(posteriors.tolist(), counts.tolist(), strict=True):
        rows = k_xu[start:start + count].reshape(count * q, m)
        parts.append((rows @ a[k]).view(count, q, m))
        start += count
    return parts[0] if len(parts) == 1 else torch.cat(parts)


def _matern52_and_slope(diff: torch.Tensor, lengthscale: float, outputscale: float
                        ) -> tuple[torch.Tensor, torch.Tensor]:
    """The scaled Matérn-5/2 kernel of differences (..., 2) and the factor w with
    dk/dx = w (x - z): ``w = -(5 s / (3 l^2)) (1 + r) exp(-r)``."""
    r = diff.square().sum(-1).sqrt() * (_SQRT5 / lengthscale)
    decay = torch.exp(-r)
    kernel = outputscale * (1.0 + r + r * r / 3.0) * decay
    slope = (-5.0 * outputscale / (3.0 * lengthscale**2)) * (1.0 + r) * decay
    return kernel, slope


def robust_cholesky(matrix: torch.Tensor) -> torch.Tensor:
    """Lower Cholesky factor of a symmetric PSD matrix, with jitter escalating from 0 to 1e-6 of
    its mean diagonal.

    Where the map is confident, the variational covariance has eigenvalues near rounding level,
    and its inverse (or the inverse of an update) is singular to float64 arithmetic; a fixed
    jitter either spoils sound matrices or is too small for these.

    Raises:
        torch.linalg.LinAlgError: still not positive definite at the largest jitter.
    """
    symmetric = 0.5 * (matrix + matrix.mT)
    eye = torch.eye(symmetric.shape[-1], dtype=symmetric.dtype, device=symmetric.device)
    scale = float(torch.diagonal(symmetric).abs().mean()) or 1.0
    for jitter in (0.0, 1e-12, 1e-10, 1e-8, 1e-6):
        factor, info = torch.linalg.cholesky_ex(symmetric + jitter * scale * eye)
        if int(info) == 0:
            return factor
    return torch.linalg.cholesky(symmetric + 1e-6 * scale * eye)


@dataclass
class SparsePosterior:
    """A frozen whitened SVGP posterior (normalised inputs, standardised outputs inside).

    Attributes:
        inducing: (m, 2) inducing points in normalised coordinates.
        chol_kuu: (m, m) Cholesky factor L of K_uu (+ jitter).
        mean_v: (m,) whitened variational mean.
        chol_s: (m, m) lower Cholesky factor of the whitened variational covariance.
        lengthscale, outputscale, constant, noise: kernel, mean and likelihood (standardised).
        origin, scale: local frame -> normalised inputs, ``(p - origin) / scale``.
        output_mean, output_scale: standardised -> metres, ``z * scale + mean``.
        batch: points per prediction batch.
    """

    inducing: torch.Tensor
    chol_kuu: torch.Tensor
    mean_v: torch.Tensor
    chol_s: torch.Tensor
    lengthscale: float
    outputscale: float
    constant: float
    noise: float
    origin: np.ndarray
    scale: float
    output_mean: float
    output_scale: float
    batch: int = 2_048
    _alpha: torch.Tensor | None = field(default=None, repr=False)
    _a: torch.Tensor | None = field(default=None, repr=False)
    _cast: dict[torch.dtype, tuple[torch.Tensor, ...]] = field(default_factory=dict, repr=False)

    # --- derived terms ------------------------------------------------------------------
    def _terms(self) -> tuple[torch.Tensor, torch.Tensor]:
        if self._alpha is None or self._a is None:
            m = len(self.inducing)
            eye = torch.eye(m, dtype=self.chol_kuu.dtype, device=self.chol_kuu.device)
            inv_l = torch.linalg.solve_triangular(self.chol_kuu, eye, upper=False)
            self._alpha = inv_l.mT @ self.mean_v
            self._a = inv_l.mT @ (self.chol_s @ self.chol_s.mT - eye) @ inv_l
        return self._alpha, self._a

    def _joint_terms(self, dtype: torch.dtype) -> tuple[torch.Tensor, ...]:
        """(origin, inducing, alpha, A) in ``dtype``, cast once: BoTorch evaluates :meth:`joint`
        thousands of times a plan in float64, and casting the (m, m) A each time cost a few
        per cent of an evaluation. A posterior with other terms (:meth:`condition`,
        :meth:`to`) starts with an empty cache."""
        if dtype not in self._cast:
            alpha, a = self._terms()
            origin = torch.as_tensor(self.origin, dtype=dtype, device=self.chol_kuu.device)
            self._cast[dtype] = (origin, self.inducing.to(dtype), alpha.to(dtype), a.to(dtype))
        return self._cast[dtype]

    @property
    def dtype(self) -> torch.dtype:
        return self.chol_kuu.dtype

    def to(self, device: torch.device) -> SparsePosterior:
        """The same posterior with its tensors on ``device``."""
        if self.chol_kuu.device == device:
            return self
        return replace(self, inducing=self.inducing.to(device), chol_kuu=self.chol_kuu.to(device),
                       mean_v=self.mean_v.to(device), chol_s=self.chol_s.to(device),
                       _alpha=None, _a=None, _cast={})

    @property
    def prior_std(self) -> float:
        """Prior standard deviation of unseen seabed, standardised units."""
        return math.sqrt(self.outputscale)

    def normalise(self, x: np.ndarray, y: np.ndarray) -> torch.Tensor:
        """Local points (any matching shapes) -> (n, 2) normalised tensor."""
        pts = (np.stack([np.ravel(x), np.ravel(y)], 1) - self.origin) / self.scale
        return torch.as_tensor(pts, dtype=self.dtype, device=self.chol_kuu.device)

    # --- prediction ---------------------------------------------------------------------
    def predict_standardised(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and std in standardised output units, the shape of ``x``."""
        return self._standardised(x, y)

    def _standardised(self, x: np.ndarray, y: np.ndarray,
                      rows: list[torch.Tensor] | None = None) -> tuple[np.ndarray, np.ndarray]:
        mean, var = self._predict(x, y, variance=True, rows=rows)
        assert var is not None
        return mean, np.sqrt(np.clip(var, 0.0, None))

    def _relative(self, mean: np.ndarray, std: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return (mean - self.constant) / self.prior_std, std / self.prior_std

    def predict_standardised_mean(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """:meth:`predict_standardised`'s mean to the bit, without the variance."""
        mean, _ = self._predict(x, y, variance=False)
        return mean

    def predict_mean(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Posterior mean of the elevation in metres, the shape of ``x``: :meth:`predict`'s to
        the bit, without the variance, which costs a matrix product per point where the mean
        costs a dot product."""
        mean, _ = self._predict(x, y, variance=False)
        return mean * self.output_scale + self.output_mean

    def kernel_rows(self, pts: torch.Tensor) -> Iterator[torch.Tensor]:
        """K_xu of normalised points (n, 2), one (batch, m) block per prediction batch."""
        for start in range(0, len(pts), self.batch):
            yield matern52_predictive(pts[start:start + self.batch], self.inducing,
                                      self.lengthscale, self.outputscale)

    def _predict(self, x: np.ndarray, y: np.ndarray, variance: bool,
                 rows: list[torch.Tensor] | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """Standardised mean and (with ``variance``) latent variance, the shape of ``x``;
        ``rows``: the kernel rows of each batch of the points, if known (:class:`PointSet`)."""
        shape = np.shape(x)
        pts = self.normalise(x, y)
        alpha, a = self._terms()
        mean = np.empty(len(pts))
        var = np.empty(len(pts)) if variance else None
        with torch.no_grad():
            batches = rows if rows is not None else self.kernel_rows(pts)
            for start, k_xu in zip(range(0, len(pts), self.batch), batches, strict=True):
                mean[start:start + self.batch] = (self.constant + k_xu @ alpha).double().cpu()
                if var is not None:
                    var[start:start + self.batch] = (
                        self.outputscale + ((k_xu @ a) * k_xu).sum(-1)).double().cpu()
        return mean.reshape(shape), None if var is None else var.reshape(shape)

    def predict(self, x: np.ndarray, y: np.ndarray, include_noise: bool = False
                ) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and std of the elevation in metres, the shape of ``x``."""
        mean, std = self.predict_standardised(x, y)
        if include_noise:
            std = np.sqrt(std**2 + self.noise)
        return mean * self.output_scale + self.output_mean, std * self.output_scale

    def predict_relative(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Anomaly and sigma in units of the prior sigma (unseen seabed: 0 and 1)."""
        return self._relative(*self.predict_standardised(x, y))

    def predict_relative_at(self, points: PointSet) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`predict_relative` at a :class:`PointSet`, to the bit, its kernel rows
        computed once for every posterior that shares these inducing points and kernel."""
        return self._relative(*self._standardised(points.x, points.y, points.rows(self)))

    def joint_relative(self, points: torch.Tensor, closed_form_gradient: bool = False
                       ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`joint` in relative units: mean (..., q) and covariance (..., q, q)."""
        mean, cov = self.joint(points, closed_form_gradient)
        return (mean - self.constant) / self.prior_std, cov / self.outputscale

    def joint(self, points: torch.Tensor, closed_form_gradient: bool = False
              ) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint posterior at local points, differentiable in ``points`` (for BoTorch).

        Args:
            points: (..., q, 2) local coordinates in metres.
            closed_form_gradient: differentiate through one node whose backward is the
                closed-form gradient (:class:`_JointPosterior`), instead of autograd through
                each kernel operation: the same values, gradients equal to rounding, fewer
                operations.

        Returns:
            mean (..., q) and covariance (..., q, q), standardised units.
        """
        origin, z, alpha, a = self._joint_terms(points.dtype)
        x = (points - origin.to(points.device)) / self.scale
        if closed_form_gradient:
            return _JointPosterior.apply(x, z.to(points.device), alpha.to(points.device),
                                         a.to(points.device), self.lengthscale,
                                         self.outputscale, self.constant)
        k_xu = matern52(x, z.to(points.device), self.lengthscale, self.outputscale)
        k_xx = matern52(x, x, self.lengthscale, self.outputscale)
        mean = self.constant + k_xu @ alpha.to(points.device)
        cov = k_xx + k_xu @ a.to(points.device) @ k_xu.mT
        return mean, cov

    # --- conditioning -------------------------------------------------------------------
    def condition(self, x: np.ndarray, y: np.ndarray, values: np.ndarray,
                  noise: float | None = None) -> SparsePosterior:
        """This posterior after observing standardised ``values`` at local (x, y).

        Closed form (see the module docstring); inducing points and hyperparameters stay.

        Args:
            x, y: (n,) local coordinates, m.
            values: (n,) observations in standardised output units.
            noise: observation noise variance (standardised); default the likelihood's.
        """
        noise = self.noise if noise is None else noise
        dt = torch.float64
        l_kuu = self.chol_kuu.to(dt)
        pts = self.normalise(x, y).to(dt)
        k_xu = matern52(pts, self.inducing.to(dt), self.lengthscale, self.outputscale)
        b = torch.linalg.solve_triangular(l_kuu, k_xu.mT, upper=False).mT  # K_xu L^-T
        s_chol = self.chol_s.to(dt)
        s_inv = torch.cholesky_inverse(s_chol)
        precision = s_inv + b.mT @ b / noise
        resid = torch.as_tensor(np.ravel(values), dtype=dt, device=pts.device) - self.constant
        rhs = s_inv @ self.mean_v.to(dt) + b.mT @ resid / noise
        p_chol = robust_cholesky(precision)
        mean_v = torch.cholesky_solve(rhs[:, None], p_chol)[:, 0]
        # chol of P^-1: P = R R^T  =>  P^-1 = R^-T R^-1; take the lower factor of that.
        chol_s = robust_cholesky(torch.cholesky_inverse(p_chol))
        return replace(self, mean_v=mean_v.to(self.dtype), chol_s=chol_s.to(self.dtype),
                       _alpha=None, _a=None, _cast={})

    def from_prior(self, x: np.ndarray, y: np.ndarray, values: np.ndarray, noise: float,
                   weights: np.ndarray | None = None) -> SparsePosterior:
        """The prior q(v) = N(0, I) conditioned on many observations: the closed-form optimum
        of an ELBO whose likelihood is Gaussian with variance ``noise`` per observation.

        The same update as :meth:`condition` from the prior, with ``B^T W B`` and ``B^T W y``
        accumulated over chunks of ``batch`` rows, so the (n, m) projection never has to fit
        in memory at once (a map's optimum over all its beams: docs/design.md, "The map at its
        optimum").

        Args:
            x, y: (n,) local coordinates, m.
            values: (n,) observations in standardised output units.
            noise: observation noise variance (standardised).
            weights: (n,) how many observations each row stands for (a tempered ELBO's
                share; the beams of a bin, at their centroid and with their mean value);
                default 1.
        """
        dt = torch.float64
        l_kuu = self.chol_kuu.to(dt)
        inducing = self.inducing.to(dt)
        m = len(inducing)
        gram = torch.zeros(m, m, dtype=dt, device=l_kuu.device)
        projected = torch.zeros(m, dtype=dt, device=l_kuu.device)
        values = np.ravel(values)
        x, y = np.ravel(x), np.ravel(y)
        w = np.ones(len(values)) if weights is None else np.ravel(weights)
        for start in range(0, len(values), self.batch):
            chunk = slice(start, start + self.batch)
            pts = self.normalise(x[chunk], y[chunk]).to(dt)
            k_ux = matern52(inducing, pts, self.lengthscale, self.outputscale)
            b_t = torch.linalg.solve_triangular(l_kuu, k_ux, upper=False)  # L^-1 K_ux
            weight = torch.as_tensor(w[chunk], dtype=dt, device=l_kuu.device)
            gram += (b_t * weight) @ b_t.mT
            resid = torch.as_tensor(values[chunk], dtype=dt, device=l_kuu.device)
            projected += b_t @ (weight * (resid - self.constant))
        precision = torch.eye(m, dtype=dt, device=l_kuu.device) + gram / noise
        p_chol = robust_cholesky(precision)
        mean_v = torch.cholesky_solve((projected / noise)[:, None], p_chol)[:, 0]
        chol_s = robust_cholesky(torch.cholesky_inverse(p_chol))
        return replace(self, mean_v=mean_v.to(self.dtype), chol_s=chol_s.to(self.dtype),
                       _alpha=None, _a=None, _cast={})


class PosteriorStack:
    """Several posteriors of one map (the map and its conditionings: the same inducing points,
    kernel and frame), evaluated together, each row of a batch on its own posterior.

    The tree's depth-1 expansions optimise on maps conditioned on different fantasised swaths;
    evaluating their restarts in one batch costs one pass of the kernel arithmetic instead of
    one per map (docs/design.md, "Where a plan's time could still go").

    Raises:
        ValueError: the posteriors do not share inducing points, kernel and frame.
    """

    def __init__(self, posteriors: list[SparsePosterior]) -> None:
        if not posteriors:
            raise ValueError("PosteriorStack needs at least one posterior")
        first = posteriors[0]
        shared = ("lengthscale", "outputscale", "constant", "scale")
        for other in posteriors[1:]:
            if not (torch.equal(other.inducing, first.inducing)
                    and all(getattr(other, k) == getattr(first, k) for k in shared)
                    and np.array_equal(other.origin, first.origin)):
                raise ValueError("PosteriorStack: the posteriors are not one map's (inducing "
                                 "points, kernel or frame differ)")
        self.first = first
        self.size = len(posteriors)
        terms = [p._joint_terms(torch.float64) for p in posteriors]
        self._origin, self._inducing = terms[0][0], terms[0][1]
        self._alpha = torch.stack([t[2] for t in terms])  # (N, m)
        self._a = torch.stack([t[3] for t in terms])  # (N, m, m)

    def joint_relative(self, points: torch.Tensor, which: torch.Tensor,
                       closed_form_gradient: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """Joint posterior of each row on its own posterior, relative units.

        Args:
            points: (b, q, 2) local points, m, float64.
            which: (b,) index of each row's posterior.
            closed_form_gradient: differentiate through one node with the closed-form
                backward (:class:`_JointPosterior`), as :meth:`SparsePosterior.joint` does.

        Returns:
            mean (b, q) and covariance (b, q, q), as :meth:`SparsePosterior.joint_relative`
            gives them row by row.
        """
        p = self.first
        x = (points - self._origin) / p.scale
        if closed_form_gradient:
            mean, cov = _JointPosterior.apply(x, self._inducing, self._alpha, self._a,
                                              p.lengthscale, p.outputscale, 0.0, which)
            return mean / p.prior_std, cov / p.outputscale
        k_xu = matern52(x, self._inducing, p.lengthscale, p.outputscale)
        k_xx = matern52(x, x, p.lengthscale, p.outputscale)
        mean = (k_xu @ self._alpha[which].unsqueeze(-1)).squeeze(-1)
        cov = k_xx + k_xu @ self._a[which] @ k_xu.mT
        return mean / p.prior_std, cov / p.outputscale
