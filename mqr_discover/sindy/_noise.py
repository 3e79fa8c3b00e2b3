"""The errors-in-variables correction of the weak-form regression: its sufficient statistics
made unbiased for Gaussian noise of known size in the states.

Noise in the states enters the candidate terms as well as the rates, so that least squares on
noisy data is biased (errors in variables): the noise's variance adds to the Gram matrix of
the candidates (attenuating the coefficients), and the noise shared by a candidate and the
rate integrated from the same samples biases their products (aliases of the true terms then
absorb the misfit). A bootstrap over trajectories does not see a bias: every resample carries
the same noise.

The weak form's rows are linear in the sampled values: a row is ``θ_k = Σ_i w_ki f(y_i)`` over
the samples ``y_i = x_i + e_i``, a rate ``r_k = Σ_i d_ki y_i``
(:func:`~mqr_discover.sindy._rows.weak_operators`). For independent Gaussian noise of standard
deviation ``σ_v`` on each state variable ``v``, a monomial ``Π_v x_v^{n_v}`` of the clean
states has the unbiased estimate ``Π_v σ_v^{n_v} He_{n_v}(y_v / σ_v)`` (probabilists' Hermite
polynomials: ``y² − σ²`` for a square). With ``H_a`` the estimate of candidate ``a``:

- rows ``θ̃_k = Σ_i w_ki H_a(y_i)`` are unbiased, and so are products of rows over distinct
  samples; the Gram matrix ``Σ_k θ̃_ka θ̃_kb`` is biased only by the terms of one sample,
  ``Σ_i (Σ_k w_ki²) (H_a H_b − H_ab)(y_i)``, which are subtracted (``H_ab``, the estimate of
  the product monomial);
- the products with the rates, likewise by ``Σ_i (Σ_k w_ki d_ki) (H_a y_v − H_{a·x_v})(y_i)
  = Σ_i (Σ_k w_ki d_ki) n_v σ_v² H_{a / x_v}(y_i)``;
- the squares of the rates, by ``σ_v² Σ_i Σ_k d_ki²``.

The corrected statistics are unbiased for those of the clean data; no noise is simulated, so
none is added. The regression, its selection, the bootstrap and the mobilities then run on
them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ._library import STATE
from ._regression import Statistics

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def hermite_powers(y: FloatArray, sigma: FloatArray, max_power: int) -> FloatArray:
    """Unbiased estimates of ``x^n`` from ``y = x + e``, ``e ~ N(0, σ²)``, for n = 0 … max_power.

    Parameters
    ----------
    y : ndarray, shape (n_samples, n_vars)
    sigma : ndarray, shape (n_vars,)
        Noise standard deviation of each column (0: exact).
    max_power : int

    Returns
    -------
    ndarray, shape (max_power + 1, n_samples, n_vars)
        ``σ^n He_n(y / σ)``, by the recurrence ``h_{n+1} = y h_n − n σ² h_{n−1}``.
    """
    out = np.empty((max_power + 1, *y.shape))
    out[0] = 1.0
    if max_power >= 1:
        out[1] = y
    var = np.square(sigma)
    for n in range(1, max_power):
        out[n + 1] = y * out[n] - n * var * out[n - 1]
    return out


def _product(h: FloatArray, exps: IntArray) -> FloatArray:
    """``Π_v h[exps[..., v], :, v]`` for exponent rows ``exps`` (..., n_vars): shape
    (n_samples, ...)."""
    n_vars = h.shape[2]
    out = np.ones((h.shape[1], *exps.shape[:-1]))
    for v in range(n_vars):
        out *= np.moveaxis(h[exps[..., v], :, v], -1, 0)
    return out


def corrected_statistics(
    stats: Statistics,
    operators: Sequence[tuple[FloatArray, FloatArray]],
    z: Sequence[FloatArray],
    exponents: IntArray,
    keep_cols: IntArray,
    noise_std: FloatArray,
) -> Statistics:
    """The statistics of the weak-form rows of ``z`` made unbiased for the clean data
    (module docstring).

    Parameters
    ----------
    stats : Statistics
        Of ``z`` as fitted (its counts and pre-scaling are kept).
    operators : sequence of (ndarray, ndarray)
        Per trajectory the weak form's ``W``, ``D``, each (n_rows, n_samples_k).
    z : sequence of ndarray, each (n_samples_k, 9)
        The data, scaled units (µm/s, pAm2, mT, mT/s); the inputs are exact.
    exponents : ndarray of int, shape (n_full, 9)
        The whole tensor library (state part of degree <= 2 or more, inputs exact).
    keep_cols : ndarray of int
        The kept monomials.
    noise_std : ndarray, shape (5,)
        Noise standard deviation of ``vx vy mx my mz`` [µm/s, pAm2].

    Returns
    -------
    Statistics
    """
    n_state = len(STATE)
    sigma = np.asarray(noise_std, dtype=np.float64)
    var = np.square(sigma)
    # the distinct state and input parts of the candidates, and each candidate's
    s_parts, s_of = np.unique(exponents[:, :n_state], axis=0, return_inverse=True)
    u_parts, u_of = np.unique(exponents[:, n_state:], axis=0, return_inverse=True)
    s_of, u_of = s_of.reshape(-1), u_of.reshape(-1)
    deg = int(s_parts.sum(1).max(initial=0))
    pair = s_parts[:, None, :] + s_parts[None, :, :]  # (S, S, 5)
    # each state part divided by x_v (0 where it holds no x_v: its weight n_v is 0 then)
    lowered = np.maximum(s_parts[:, None, :] - np.eye(n_state, dtype=np.int64)[None], 0)
    scale = stats.full_scale
    n_full = len(exponents)
    grams, crosses, squares = [], [], []
    full_gram = np.zeros((n_full, n_full))
    for zi, (w, d) in zip(z, operators, strict=True):
        y = zi[:, :n_state]
        h = hermite_powers(y, sigma, max(2 * deg, 1))
        u = np.ones((len(zi), len(u_parts)))
        for j in range(u_parts.shape[1]):
            u *= zi[:, n_state + j, None] ** u_parts[None, :, j]
        hs = _product(h, s_parts)  # (n, S): unbiased state parts
        theta = w @ (hs[:, s_of] * u[:, u_of])
        rates = d @ y
        # one-sample terms of the Gram matrix: Σ_i ω_i u_α u_β (H_p H_q − H_{p+q})
        omega = np.sum(np.square(w), axis=0)  # (n,)
        excess = hs[:, :, None] * hs[:, None, :] - _product(h, pair)  # (n, S, S)
        t = np.einsum("i,ipq,ia,ib->pqab", omega, excess, u, u, optimize=True)
        gram = theta.T @ theta - t[s_of[:, None], s_of[None, :], u_of[:, None], u_of[None, :]]
        # one-sample terms of the products with the rates: Σ_i ν_i u_α n_v σ_v² H_{p/x_v}
        nu = np.sum(w * d, axis=0)  # (n,)
        below = _product(h, lowered.reshape(-1, n_state)).reshape(len(zi), len(s_parts), n_state)
        tc = np.einsum("i,ia,ipv->pav", nu, u, below, optimize=True)
        corr = s_parts[s_of] * var[None, :] * tc[s_of, u_of]  # (F, 5)
        cross = theta.T @ rates - corr
        sq = np.sum(np.square(rates), axis=0) - var * float(np.sum(np.square(d)))
        a = gram / np.outer(scale, scale)
        full_gram += a
        grams.append(a[np.ix_(keep_cols, keep_cols)])
        crosses.append((cross / scale[:, None])[keep_cols])
        squares.append(np.maximum(sq, 0.0))
    return Statistics(
        gram=np.stack(grams),
        cross=np.stack(crosses),
        squares=np.stack(squares),
        counts=stats.counts,
        col_scale=stats.col_scale,
        full_gram=full_gram,
        full_scale=scale,
    )
