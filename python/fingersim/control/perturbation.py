"""A velocity loop under perturbation sequences: fmpy's Jacobi scheme, linear prediction and l1 bound.

fmpy's SSP simulator (a plain Jacobi scheme, see
:func:`fingersim.cosim.run_ssp`) runs a loop whose connections pass through
direct feedthrough differently from the master: a controller with a
feedforward input receives it one step late, and its command, read right
after its step, carries the feedforward and reference terms of the step
before. Both are exact perturbation sequences of the master's run
(:func:`jacobi_perturbation`). Their effect on the plant outputs is bounded
by the peak-to-peak (l1) gain of the linear closed loop from the
perturbations to the outputs (:func:`perturbation_response`): for every
output j, ``|dy_j| <= sum_i L1[j, i] max_k |u_i[k]|``.
"""

from __future__ import annotations

import numpy as np

from .design import VelocityDesign
from .runtime import reference_state_gain

__all__ = ["jacobi_perturbation", "perturbed_loop", "simulate_linear", "l1_norms", "perturbation_response"]


def jacobi_perturbation(design: VelocityDesign, reference, feedforward=None, first_feedforward=None,
                        reference_state: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """What fmpy's Jacobi scheme changes in a velocity loop, as two perturbation sequences.

    From the controller inputs the master recorded (f_k: feedforward, r_k:
    reference; e_k = Kx Nx r_k + f_k, what the controller adds to its linear
    command). In fmpy's iteration k the controller holds the feedforward its
    input had after iteration k-1, ``f'_k = f_(k-1)`` (``f'_0 = 0``, ``f'_1``
    = what the feedforward source gives for zero inputs): the *consistent*
    perturbation ``p_k = f'_k - f_k`` (plant and predictor both see it); and
    the command fmpy reads after the controller's step carries the held
    ``e'_k`` to the plant's step k+1 while the controller counted ``e'_(k+1)``
    there: the *plant-only* perturbation ``d_(k+1) = e'_k - e'_(k+1)``.
    Without feedthrough (no feedforward, no reference state) both are zero.

    Parameters
    ----------
    design : VelocityDesign
    reference : array_like
        The references the controller received, shape ``(n, n_commands)``.
    feedforward : array_like, optional
        The feedforward it received, the same shape (None: no feedforward input).
    first_feedforward : array_like, optional
        The feedforward source's output for zero inputs (fmpy's first iteration);
        needed with ``feedforward``.
    reference_state : bool
        The controller's state feedback acts on ``xhat - r``.

    Returns
    -------
    p, d : numpy.ndarray
        The consistent and the plant-only perturbation, each ``(n, n_commands)``.
    """
    r = np.asarray(reference, dtype=float)
    n, nu = r.shape
    f = np.asarray(feedforward, dtype=float) if feedforward is not None else np.zeros((n, nu))
    fp = np.zeros_like(f)
    if feedforward is not None:
        fp[1] = first_feedforward
        fp[2:] = f[1:-1]
    rp = r.copy()
    rp[0] = 0.0
    R = reference_state_gain(design) if reference_state else np.zeros((nu, nu))
    ep = rp @ R.T + fp
    p = fp - f
    d = np.zeros_like(ep)
    d[1:] = ep[:-1] - ep[1:]
    return p, d


def perturbed_loop(design: VelocityDesign) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The linear closed loop (the design's plant) with the perturbations of :func:`jacobi_perturbation` as inputs.

    Parameters
    ----------
    design : VelocityDesign
        Its first design point is used.

    Returns
    -------
    A, B, C : numpy.ndarray
        ``x+ = A x + B (p, d)``, ``y = C x``: inputs the consistent
        perturbation p (seen by plant and predictor) then the plant-only d;
        outputs the plant outputs.
    """
    pt = design.points[0]
    Ad, Bd, Cd = pt.Ad, pt.Bd, pt.Cd
    Ac, Bc, Cc = pt.Ac, pt.Bc, pt.Cc
    nx, ny = Ad.shape[0], Cd.shape[0]
    Bcy = Bc[:, ny:]
    Bff = pt.Baw.copy()
    Bff[nx:] = 0.0
    A = np.block([[Ad, Bd @ Cc], [Bcy @ Cd, Ac]])
    B = np.block([[Bd, Bd], [Bff, np.zeros_like(Bff)]])
    C = np.hstack([Cd, np.zeros((ny, A.shape[0] - nx))])
    return A, B, C


def simulate_linear(A, B, C, u) -> np.ndarray:
    """Response of ``x+ = A x + B u``, ``y = C x`` from rest to the input rows ``u`` (one per step).

    Parameters
    ----------
    A, B, C : array_like
    u : array_like
        Shape ``(n, inputs)``.

    Returns
    -------
    numpy.ndarray
        ``y``, shape ``(n, outputs)``; row k is the output before input k acts.
    """
    x = np.zeros(A.shape[0])
    y = np.empty((len(u), C.shape[0]))
    for k in range(len(u)):
        y[k] = C @ x
        x = A @ x + B @ u[k]
    return y


def l1_norms(A, B, C, horizon: int = 4000) -> np.ndarray:
    """Peak-to-peak gains of a stable discrete system: ``sum_k |C A^k B|`` per input -> output pair.

    Parameters
    ----------
    A, B, C : array_like
    horizon : int
        Terms of the sum (the impulse response must have died out by then).

    Returns
    -------
    numpy.ndarray
        Shape ``(outputs, inputs)``.

    Examples
    --------
    >>> float(l1_norms([[0.5]], [[1.0]], [[1.0]], horizon=60)[0, 0])   # 1 + 1/2 + 1/4 + ...
    2.0
    """
    A, B, C = (np.asarray(a, dtype=float) for a in (A, B, C))
    out = np.zeros((C.shape[0], B.shape[1]))
    X = B.copy()
    for _ in range(horizon):
        out += np.abs(C @ X)
        X = A @ X
    return out


def perturbation_response(design: VelocityDesign, p, d, horizon: int = 4000) -> dict:
    """The linear loop's response to the perturbations of :func:`jacobi_perturbation` and its l1 bound.

    Parameters
    ----------
    design : VelocityDesign
    p, d : array_like
        The consistent and the plant-only perturbation, each ``(n, n_commands)``.
    horizon : int
        See :func:`l1_norms`.

    Returns
    -------
    dict
        ``bound``: per plant output, ``sum_i L1[j, i] max_k |u_i|`` with u = (p, d);
        ``prediction``: the linear response to the very sequences, ``(n, outputs)``.
    """
    A, B, C = perturbed_loop(design)
    u = np.hstack([p, d])
    G = l1_norms(A, B, C, horizon)
    peaks = np.max(np.abs(u), axis=0)
    return {"bound": [float(G[i] @ peaks) for i in range(C.shape[0])], "prediction": simulate_linear(A, B, C, u)}
