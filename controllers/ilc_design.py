"""Learning-law designs from a plant model, each returning the block the master runs with what
it predicts.

The model P is the discrete-time system from the learnt input to the tracked output (with
any feedback already closed around the plant), at the trial's step. Every design returns a
:class:`Design`: ``law`` (a block: :class:`controllers.learning.LearningFeedforward` or
:class:`controllers.norm_optimal.NormOptimalFeedforward`), ``analysis`` (its convergence on
P: ρ, σ_max, sup over frequency, monotonic or not) and ``robust`` (the worst long-trial
factor per trial when the true plant is P (1 + Δ) with |Δ| ≤ ``delta``, at its worst
frequency: at most 1 means no frequency of the error grows under that model error; a factor
of exactly 1 is a frequency the law does not learn at, e.g. where the model rolls off).

- :func:`lead_design`: P-type with a non-causal lead of any length (default the relative
  degree r; default gain :func:`default_gain`, from the frequency-domain condition);
- :func:`inversion_design`: L = gain (z^r P)^-1, the model's inverse (minimum-phase models
  only: an unstable inverse is refused with the zeros that make it so);
- :func:`q_filter_design`: the same law with a zero-phase Q-filter whose cut-off is the
  largest below the failing band that brings |Q|² |1 − L P_s| below 1;
- :func:`norm_optimal`: norm-optimal ILC (:mod:`cosim.analysis.norm_optimal`).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from cosim.analysis import norm_optimal as nopt
from cosim.analysis.ilc import ILCAnalysis, analyze_law, frequency_response, markov, relative_degree, shifted

from .learning import LearningFeedforward
from .norm_optimal import NormOptimalFeedforward

__all__ = ["Design", "lead_design", "default_gain", "inversion_design", "q_filter_design", "norm_optimal"]


@dataclass
class Design:
    law: object
    """The block to run (its ``operators`` or ``design`` carry the law)."""
    analysis: ILCAnalysis | None
    delta: float
    robust: float | None
    """Worst long-trial factor per trial under a multiplicative model error |Δ| ≤ delta."""

    def summary(self) -> dict:
        out = {"delta": self.delta, "robust_factor": self.robust,
               "robust_no_growth": None if self.robust is None else bool(self.robust <= 1.0 + 1e-9)}
        a = self.analysis
        if a is not None:
            out.update(spectral_radius=a.spectral_radius, lifted_sigma_max=a.lifted_sigma_max,
                       freq_sup=a.freq_sup, monotonic=bool(a.monotonic), asymptotic=bool(a.asymptotic),
                       verdict=a.verdict)
        return out


def _analysed(P, law: LearningFeedforward, delta: float) -> Design:
    analysis = analyze_law(P, law)
    return Design(law, analysis, delta, analysis.robust_sup(delta))


def lead_design(P, horizon: int, gain=None, lead: int | None = None,
                q_filter_hz: float | None = None, delta: float = 0.2) -> Design:
    """P-type ILC u_{k+1} = Q (u_k + gain e_k(t + lead)); square P."""
    P = _as_ss(P)
    lead = relative_degree(P) if lead is None else int(lead)
    gain = default_gain(P, lead) if gain is None else gain
    law = LearningFeedforward(gain, P.dt, horizon, lead, q_filter_hz)
    return _analysed(P, law, delta)


SAFE_GROWTH = 1.01
"""The most a default P-type gain lets any frequency of the error grow per trial."""


def default_gain(P, lead: int, points: int = 4000) -> np.ndarray:
    """The P-type gain when none is given: gamma h_r^-1 (h_r: the Markov parameter at the
    lead), gamma from the frequency-domain condition on M = h_r^-1 z^lead P:

    - gamma = 1 (the first sample's error learnt in one trial) if sigma_max(I - M) < 1 at
      every frequency: the law converges monotonically;
    - else the largest gamma, at most the one that learns the static error in one trial,
      for which no frequency grows by more than ``SAFE_GROWTH`` per trial
      (sup sigma_max(I - gamma M) is convex in gamma and 1 at gamma = 0: a bisection).
      h_r^-1 alone is 2e6 on a stiff mass-spring-damper sampled at 1 ms, and the error then
      grows by orders of magnitude a trial; a Q-filter (``q_filter_design``) cuts the band
      that fails, after which a larger gain can be given."""
    first = np.atleast_2d(markov(P, lead + 1)[lead])
    if abs(np.linalg.det(first)) < 1e-300:
        raise ValueError(f"the model's Markov parameter at the lead ({lead}) is singular: give the gain")
    inverse = np.linalg.inv(first)
    f = np.linspace(0.0, 0.5 / P.dt, points)
    M = np.einsum("ij,fjk->fik", inverse, frequency_response(shifted(P, lead), f))
    eye = np.eye(M.shape[1])

    def worst(gamma):
        factors = np.linalg.svd(eye - gamma * M, compute_uv=False)[:, 0]
        return float(np.max(np.where(np.isfinite(factors), factors, np.inf)))

    if worst(1.0) < 1.0:
        return inverse
    dc = M[0].real
    static = 1.0 / np.max(np.abs(np.linalg.eigvals(dc))) if np.isfinite(dc).all() and dc.any() else 1.0
    low, high = 0.0, min(1.0, static)
    if worst(high) <= SAFE_GROWTH:
        return high * inverse
    for _ in range(60):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if worst(mid) <= SAFE_GROWTH else (low, mid)
    return low * inverse


def inversion_design(P, horizon: int, gain: float = 1.0, q_filter_hz: float | None = None,
                     delta: float = 0.2) -> Design:
    """L = gain (z^r P)^-1 with the lead r = P's relative degree; square P."""
    P = _as_ss(P)
    r = relative_degree(P)
    Ps = shifted(P, r)
    D = np.atleast_2d(Ps.D)
    if Ps.ninputs != Ps.noutputs or abs(np.linalg.det(D)) < 1e-300:
        raise ValueError("plant inversion needs a square model with an invertible first Markov parameter")
    Dinv = np.linalg.inv(D)
    inverse = control.ss(Ps.A - Ps.B @ Dinv @ Ps.C, Ps.B @ Dinv, -Dinv @ Ps.C, Dinv, P.dt)
    poles = np.linalg.eigvals(inverse.A) if inverse.nstates else np.zeros(0)
    outside = poles[np.abs(poles) >= 1.0]
    if outside.size:
        raise ValueError(f"the model is not minimum phase (zeros {np.round(outside, 6).tolist()} on "
                         "or outside the unit circle): its inverse is unstable; use norm_optimal "
                         "or lead_design")
    law = LearningFeedforward(gain * inverse, P.dt, horizon, r, q_filter_hz)
    return _analysed(P, law, delta)


def q_filter_design(P, law: LearningFeedforward, delta: float = 0.2) -> Design:
    """``law`` with the zero-phase Q-filter that restores |Q|^2 |1 - L P_s| < 1, if one does
    (ValueError if the law fails at zero frequency, where a low-pass passes everything)."""
    plain = analyze_law(P, law)
    if plain.freq_sup < 1.0:
        return Design(law, plain, delta, plain.robust_sup(delta))
    cutoff = plain.q_cutoff_hz
    if cutoff is None:
        raise ValueError("the law fails at zero frequency: no low-pass Q-filter restores it "
                         "(lower its gain or design it again)")
    ops = law.operators
    filtered = LearningFeedforward(ops.L, law.sample_time, law.horizon, ops.lead, cutoff)
    return _analysed(P, filtered, delta)


def norm_optimal(G, horizon: int, Q=1.0, S=1e-6, R=0.0, delta: float = 0.2,
                 frequencies_hz=None) -> Design:
    """The norm-optimal law for model G; ``robust``: for a SISO G the worst long-trial factor
    over ``frequencies_hz`` (default up to Nyquist), else None."""
    design = nopt.design(G, horizon, Q, S, R)
    law = NormOptimalFeedforward(design, design.dt)
    robust = None
    if design.system is not None and design.inputs == design.outputs == 1:
        f = np.linspace(0.0, 0.5 / design.dt, 2000) if frequencies_hz is None else frequencies_hz
        robust = float(np.max(design.robust_factor(delta, f)))
    return Design(law, None, delta, robust)


def _as_ss(P) -> control.StateSpace:
    P = P if isinstance(P, control.StateSpace) else control.ss(P)
    if not P.isdtime(strict=True):
        raise ValueError("the model must be discrete-time at the trial's step")
    return P
