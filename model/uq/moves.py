"""MCMC proposal moves for :mod:`emcee` ensembles (the calibration's sampler).

:class:`SnookerMove` is the differential-evolution snooker update of ter Braak & Vrugt (2008),
vectorised over the walkers of a half-ensemble. It replaces ``emcee.moves.DESnookerMove`` of
emcee 3.1.6, which scales its direction by ``|x - z|^(-1/2)`` instead of ``|x - z|^(-1)``
(so the step along the snooker line is multiplicative in ``|x - z|``) and takes half the
Jacobian exponent: the chain's stationary law is then not the target. On an 8-dimensional
standard normal that move alone gives variances of 0.64 instead of 1 (fixed upstream after
that release, emcee pull request 531); this one gives 1.00 (``tests/uq/test_calibrate.py``).

:class:`KDEMove` is emcee's kernel-density independence move (a Gaussian KDE of the other
half, Scott's bandwidth), with the density and the draws computed directly instead of
through ``scipy.stats.gaussian_kde`` (whose input checks cost more than the arithmetic at
tens of walkers). :class:`DEMove` is emcee's own. All three accept or reject a half-ensemble
in one vectorised comparison (:class:`VectorisedAcceptance`) where emcee loops over the
walkers in Python; the random numbers drawn, and so the chains, are the same.

On the calibration's 96-walker ensembles (a likelihood of about 1 ms per half) these took
each step from 3.0 to 2.5 ms. :class:`VectorisedSampler` takes a half-ensemble's
log-probabilities as one array (69 -> 36 us a call).

Reference: C. J. F. ter Braak, J. A. Vrugt, "Differential Evolution Markov Chain with snooker
updater and fewer chains", Statistics and Computing 18 (2008) 435-446, section 3.
"""

from __future__ import annotations

import numpy as np
from emcee import EnsembleSampler
from emcee.moves import DEMove as _EmceeDEMove
from emcee.moves.red_blue import RedBlueMove
from emcee.state import State
from scipy.linalg import solve_triangular
from scipy.special import logsumexp

__all__ = ["DEMove", "KDEMove", "QuadraticShear", "ShearedTarget", "SnookerMove",
           "VectorisedAcceptance", "VectorisedSampler"]


class VectorisedSampler(EnsembleSampler):
    """emcee's ensemble sampler for a vectorised log-probability without blobs
    (``vectorize=True``): a half-ensemble's log-probabilities are taken as one array, where
    emcee first tries each as a tuple of blobs and then converts them walker by walker.
    The same checks (no infinite or NaN coordinates, no NaN log-probability), the same
    chains."""

    def compute_log_prob(self, coords):
        p = np.asarray(coords)
        if np.any(np.isinf(p)):
            raise ValueError("At least one parameter value was infinite")
        if np.any(np.isnan(p)):
            raise ValueError("At least one parameter value was NaN")
        log_prob = np.asarray(self.log_prob_fn(p), dtype=np.float64)
        if log_prob.shape != (len(p),):
            raise ValueError(f"the log-probability gave shape {log_prob.shape} for "
                             f"{len(p)} walkers; expected one value per walker")
        if np.any(np.isnan(log_prob)):
            raise ValueError("Probability function returned NaN")
        return log_prob, None


class VectorisedAcceptance:
    """Mixin for a :class:`~emcee.moves.red_blue.RedBlueMove`: ``propose`` as emcee's, with
    the Metropolis test of each half made on all its walkers at once. ``rand(n)`` yields
    the numbers that ``n`` calls of ``rand()`` would, in the same order, so a chain is the
    same as with emcee's loop."""

    def propose(self, model, state):
        nwalkers, ndim = state.coords.shape
        if nwalkers < 2 * ndim and not self.live_dangerously:
            raise RuntimeError("It is unadvisable to use a red-blue move with fewer walkers "
                               "than twice the number of dimensions.")
        self.setup(state.coords)
        accepted = np.zeros(nwalkers, dtype=bool)
        inds = np.arange(nwalkers) % self.nsplits
        if self.randomize_split:
            model.random.shuffle(inds)
        for split in range(self.nsplits):
            here = inds == split
            sets = [state.coords[inds == j] for j in range(self.nsplits)]
            q, factors = self.get_proposal(sets[split], sets[:split] + sets[split + 1:],
                                           model.random)
            new_log_probs, new_blobs = model.compute_log_prob_fn(q)
            diff = factors + new_log_probs - state.log_prob[here]
            accepted[here] = diff > np.log(model.random.rand(len(q)))
            state = self.update(state, State(q, log_prob=new_log_probs, blobs=new_blobs),
                                accepted, here)
        return state, accepted


class DEMove(VectorisedAcceptance, _EmceeDEMove):
    """emcee's differential-evolution move (ter Braak 2006; Nelson et al. 2013)."""


class KDEMove(VectorisedAcceptance, RedBlueMove):
    """Independence proposals from a Gaussian kernel density estimate of the other half of
    the ensemble: kernels at its ``n`` walkers with covariance ``h^2 cov`` (``cov`` their
    sample covariance, ``h = n^(-1/(d + 4))``, Scott's rule, as emcee's ``KDEMove`` with
    scipy's default bandwidth), accepted with the ratio of the KDE's densities at the old
    and new points.

    Parameters
    ----------
    bandwidth : float, optional
        ``h`` itself instead of Scott's rule.
    """

    def __init__(self, bandwidth: float | None = None, **kwargs):
        self.bandwidth = bandwidth
        super().__init__(**kwargs)

    def get_proposal(self, s, c, random):
        c = np.concatenate(c, axis=0)
        n, d = c.shape
        h = self.bandwidth if self.bandwidth is not None else n ** (-1.0 / (d + 4))
        chol = np.linalg.cholesky(np.atleast_2d(np.cov(c.T)) * h * h)
        pick = random.randint(n, size=len(s))
        q = c[pick] + random.standard_normal((len(s), d)) @ chol.T
        # the densities' common constants cancel in the ratio
        white = solve_triangular(chol, c.T, lower=True).T
        return q, self._log_kernel_sum(s, white, chol) - self._log_kernel_sum(q, white, chol)

    @staticmethod
    def _log_kernel_sum(x, white, chol):
        """log sum_i exp(-|L^-1 (x - c_i)|^2 / 2) at each row of x."""
        xw = solve_triangular(chol, x.T, lower=True).T
        d2 = (np.sum(xw * xw, axis=1)[:, None] + np.sum(white * white, axis=1)[None, :]
              - 2.0 * xw @ white.T)
        return logsumexp(-0.5 * np.maximum(d2, 0.0), axis=1)


class SnookerMove(VectorisedAcceptance, RedBlueMove):
    """Snooker update: for walker ``x`` pick three distinct walkers ``z, z1, z2`` of the other
    half; propose ``x' = x + gamma e (e . (z1 - z2))`` with ``e = (x - z) / |x - z|`` and
    ``gamma ~ U(gammas)``; accept with the extra factor ``(|x' - z| / |x - z|)^(d - 1)``.

    Parameters
    ----------
    gammas : (float, float)
        Range of the uniform step factor (ter Braak & Vrugt: 1.2-2.2).
    """

    def __init__(self, gammas: tuple[float, float] = (1.2, 2.2), **kwargs):
        self.gammas = (float(gammas[0]), float(gammas[1]))
        super().__init__(**kwargs)

    def get_proposal(self, s, c, random):
        c = np.concatenate(c, axis=0)
        ns, ndim = s.shape
        if len(c) < 3:
            raise ValueError("the snooker move needs at least 3 walkers in the other half")
        # three distinct walkers per proposal: the first three of a random permutation
        pick = np.argsort(random.rand(ns, len(c)), axis=1)[:, :3]
        z, z1, z2 = c[pick[:, 0]], c[pick[:, 1]], c[pick[:, 2]]
        delta = s - z
        norm = np.sqrt(np.sum(delta * delta, axis=1))
        e = delta / norm[:, None]
        gamma = random.uniform(self.gammas[0], self.gammas[1], size=ns)
        q = s + e * (gamma * np.sum(e * (z1 - z2), axis=1))[:, None]
        norm_q = np.sqrt(np.sum((q - z) ** 2, axis=1))
        return q, (ndim - 1.0) * (np.log(norm_q) - np.log(norm))


class QuadraticShear:
    """Sampler coordinates that straighten a curved ridge, fitted to pilot draws.

    With ``m`` the pilot draws' mean and ``E`` the eigenvectors of their covariance (the
    bent directions first), ``y = E^T (theta - m)``. The first ``k`` coordinates of ``y``
    are fitted by least squares as quadratics ``q(z)`` in the others,
    ``z = y[k:]``, and the sampler moves in ``w = (y[:k] - q(z), z)``. The map is a rotation
    followed by a shear, so it is one to one for any ``q`` and its Jacobian is 1: the
    target's density in ``w`` is its density at ``theta(w)``, with nothing to add. Along a
    ridge that bends (``y_0`` a function of the wider coordinates), ``w`` is a straight,
    nearly Gaussian cloud, which the affine-invariant moves cross in far fewer steps.

    :meth:`fit` chooses them, one at a time: the principal direction in which a quadratic
    in the directions still straight explains the largest share of the variance, while
    that share exceeds ``share`` (none on a Gaussian target, where the map is then only
    the rotation: the moves are affine-invariant, so the chain mixes as in ``theta``).
    """

    def __init__(self, mean, axes, k: int, coef):
        self.mean = np.asarray(mean, dtype=np.float64)
        self.axes = np.asarray(axes, dtype=np.float64)
        self.k = int(k)
        self.coef = np.asarray(coef, dtype=np.float64)  # (features, k)
        #: the share of each straightened direction's variance its quadratic explained
        self.shares: list[float] = []
        self._upper = np.triu_indices(len(self.mean) - self.k)

    @staticmethod
    def _features(z, upper):
        pairs = (z[:, :, None] * z[:, None, :])[:, upper[0], upper[1]]
        return np.concatenate([np.ones((len(z), 1)), z, pairs], axis=1)

    @classmethod
    def fit(cls, draws, share: float = 0.25, most: int | None = None
            ) -> QuadraticShear | None:
        """The shear of pilot ``draws`` (n, d), straightening at most ``most`` directions
        (default d - 1); None where the draws cannot define one (fewer than four draws per
        quadratic term, or a direction with no spread)."""
        x = np.asarray(draws, dtype=np.float64)
        n, d = x.shape
        if d < 2 or n < 4 * (1 + d + d * (d + 1) // 2):
            return None
        mean = x.mean(axis=0)
        evals, axes = np.linalg.eigh(np.cov((x - mean).T))
        if not (np.all(np.isfinite(evals)) and evals[0] > 1e-12 * evals[-1] > 0):
            return None
        y = (x - mean) @ axes
        # greedily: the direction that a quadratic in the directions left straight explains
        # best, while that share exceeds ``share`` (fitted in the straight ones only, so a
        # direction that merely mixes a little of a bent one is not taken for bent)
        bent: list[int] = []
        shares: list[float] = []
        while len(bent) < min(d - 1, d - 1 if most is None else most):
            best, best_share = -1, share
            for i in range(d):
                if i in bent:
                    continue
                z = np.delete(y, bent + [i], axis=1)
                f = cls._features(z, np.triu_indices(z.shape[1]))
                resid = y[:, i] - f @ np.linalg.lstsq(f, y[:, i], rcond=None)[0]
                explained = 1.0 - resid.var() / y[:, i].var()
                if explained > best_share:
                    best, best_share = i, explained
            if best < 0:
                break
            bent.append(best)
            shares.append(best_share)
        k = len(bent)
        straight = [i for i in range(d) if i not in bent]
        axes = axes[:, bent + straight]  # the bent ones first, as picked
        y = (x - mean) @ axes
        z = y[:, k:]
        f = cls._features(z, np.triu_indices(d - k))
        coef = np.linalg.lstsq(f, y[:, :k], rcond=None)[0] if k else np.zeros((f.shape[1], 0))
        shear = cls(mean, axes, k, coef)
        shear.shares = [float(v) for v in shares]
        return shear

    def to_theta(self, w):
        """theta at sampler coordinates ``w`` (..., d)."""
        w = np.asarray(w, dtype=np.float64)
        flat = w.reshape(-1, w.shape[-1])
        z = flat[:, self.k:]
        y = np.concatenate([flat[:, :self.k] + self._features(z, self._upper) @ self.coef, z],
                           axis=1)
        return (self.mean + y @ self.axes.T).reshape(w.shape)

    def from_theta(self, theta):
        """Sampler coordinates of ``theta`` (..., d)."""
        theta = np.asarray(theta, dtype=np.float64)
        y = (theta.reshape(-1, theta.shape[-1]) - self.mean) @ self.axes
        z = y[:, self.k:]
        w = np.concatenate([y[:, :self.k] - self._features(z, self._upper) @ self.coef, z],
                           axis=1)
        return w.reshape(theta.shape)


class ShearedTarget:
    """A log-density in the coordinates of a :class:`QuadraticShear` (Jacobian 1)."""

    def __init__(self, log_prob, shear: QuadraticShear):
        self.log_prob, self.shear = log_prob, shear

    def __call__(self, w):
        return self.log_prob(self.shear.to_theta(w))
