"""MCMC proposal moves for :mod:`emcee` ensembles (the calibration's sampler).

:class:`SnookerMove` is the differential-evolution snooker update of ter Braak & Vrugt (2008),
vectorised over the walkers of a half-ensemble. It replaces ``emcee.moves.DESnookerMove`` of
emcee 3.1.6, which scales its direction by ``|x - z|^(-1/2)`` instead of ``|x - z|^(-1)``
(so the step along the snooker line is multiplicative in ``|x - z|``) and takes half the
Jacobian exponent: the chain's stationary law is then not the target. On an 8-dimensional
standard normal that move alone gives variances of 0.64 instead of 1 (fixed upstream after
that release, emcee pull request 531); this one gives 1.00 (``tests/uq/test_calibrate.py``).

Reference: C. J. F. ter Braak, J. A. Vrugt, "Differential Evolution Markov Chain with snooker
updater and fewer chains", Statistics and Computing 18 (2008) 435-446, section 3.
"""

from __future__ import annotations

import numpy as np
from emcee.moves.red_blue import RedBlueMove

__all__ = ["SnookerMove"]


class SnookerMove(RedBlueMove):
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
