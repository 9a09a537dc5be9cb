"""The result of :func:`smcde.analysis.channels_feasibility.channels_feasibility_report`:
the feasibility of a multi-input scenario, one row per channel and one per input, and
the verdict (docs/many-inputs.md, Feasibility)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

import numpy as np
from numpy.typing import NDArray

__all__ = ["ChannelFeasibility", "InputFeasibility", "ChannelsFeasibilityReport"]


@dataclass(frozen=True)
class ChannelFeasibility:
    """The reaching condition and its consequences for channel i (sliding variable s_i).

    Attributes
    ----------
    channel, order, mu, eta : int, int, float, float
        i (from 1), n_i, mu_i and eta_i.
    disturbance_bound : float
        D_i = max |d_i(t)| over the run (the scenario's own d_i).
    f_mismatch, f_mismatch_transient : float
        max |f_i - f_hat_i| along the reference, and over the tube (sampled).
    coupling_reference, coupling_term : float
        max over u in the box [u_min, u_max] of |((B - B_hat) u)_i| along the reference,
        and over the tube (sampled).
    coupling_row_sum : float
        max over the tube of sum_j |E_ij|, E = B B_hat^-1 - I (sampled).
    uncertainty_bound : float
        Delta_i = D_i + max(both f terms) + max(both coupling terms) (inf: no tube; a
        lower bound when the fixed point was not reached, ``tube_converged``).
    eta_covers_uncertainty : bool
        eta_i >= Delta_i.
    transient_tube_radius : tuple of float
        max over time of the tube's radius in e_i^(0..n_i-1) (inf: not bounded).
    initial_sliding_variable : float
        s_i(0) (lambda = 0).
    quasi_sliding_band, band_error_bound : float
        |s_i| bound of the sampled law with Delta_i, and ||1/c_i(p)||_1 times it.
    sample_time_fits : bool
        band_error_bound <= mu_i.
    reaching_time : float
        Worst-case time for |s_i| to reach max(2 band, mu_i / (2 ||1/c_i(p)||_1)).
    predicted_time_to_accuracy : float or None
        When |e_i| + band <= mu_i is predicted from (None: not predicted; a saturating
        transient is not predicted).
    reaching_fits : bool
        predicted_time_to_accuracy <= t_final / 2.
    """

    channel: int
    order: int
    mu: float
    eta: float
    disturbance_bound: float
    f_mismatch: float
    f_mismatch_transient: float
    coupling_reference: float
    coupling_term: float
    coupling_row_sum: float
    uncertainty_bound: float
    eta_covers_uncertainty: bool
    transient_tube_radius: tuple[float, ...]
    initial_sliding_variable: float
    quasi_sliding_band: float
    band_error_bound: float
    sample_time_fits: bool
    reaching_time: float
    predicted_time_to_accuracy: float | None
    reaching_fits: bool


@dataclass(frozen=True)
class InputFeasibility:
    """What input j must deliver, and what the controller asks of it.

    Attributes
    ----------
    input, u_min, u_max : int, float, float
        j (from 1) and its limits.
    required_u_min, required_u_max : float
        Range over the run of the exact-tracking need u_req = B^-1 (y_d^(n) - f - d),
        against every |d_i| <= D_i (the true plant along the reference).
    required_exceeds_limit_fraction, required_margin : float
        Share of samples where that need leaves [u_min_j, u_max_j]; the smallest distance
        to the nearer limit (negative: outside).
    required_u_actual_min, required_u_actual_max, actual_exceeds_limit_fraction : float
        The same with the scenario's own d(t).
    reference_demand_min, reference_demand_max : float
        Range of v_ref = B_hat^-1 w_ref, w_ref_i = y_d_i^(n_i) - f_hat_i along the
        reference (the controller's demand at e = 0, lambda = 0).
    reference_demand_exceeds_fraction, reference_demand_margin : float
        Share of samples where v_ref_j leaves the limits; smallest distance to the
        nearer limit (negative: outside).
    manifold_control_min, manifold_control_max, manifold_headroom : float
        Range of v_j on the quasi-sliding bands of every channel (v_ref plus the bands'
        terms through B_hat^-1, first order), its distance to the nearer limit.
    switching_fits : bool
        That range lies inside the limits.
    initial_control : float
        v_j(0) of the controller's first sample.
    peak_transient_control : float
        max |v_j| along the predicted transients (and at t = 0).
    """

    input: int
    u_min: float
    u_max: float
    required_u_min: float
    required_u_max: float
    required_exceeds_limit_fraction: float
    required_margin: float
    required_u_actual_min: float
    required_u_actual_max: float
    actual_exceeds_limit_fraction: float
    reference_demand_min: float
    reference_demand_max: float
    reference_demand_exceeds_fraction: float
    reference_demand_margin: float
    manifold_control_min: float
    manifold_control_max: float
    manifold_headroom: float
    switching_fits: bool
    initial_control: float
    peak_transient_control: float


@dataclass(frozen=True)
class ChannelsFeasibilityReport:
    """The feasibility of a multi-input scenario (docs/many-inputs.md, Feasibility).

    Attributes
    ----------
    classification : str
        ``"FEASIBLE"``, ``"NOT GUARANTEED"`` or ``"INFEASIBLE"``.
    feasible : bool
    verdict : str
        The classification, then one sentence per finding with its numbers.
    channels : tuple of ChannelFeasibility
    inputs : tuple of InputFeasibility
    undefined_fraction : float
        Share of samples where f, f_hat, B or B_hat is not finite on the reference, or B
        is singular there (the need is then undefined).
    rcond_reference, rcond_tube : float
        The smallest rcond_1 of B_hat along the reference (every sample) and over the
        sampled tube (0: singular).
    rcond_time : float
        Where the smaller of them was found.
    b_hat_invertible : bool
        Both >= :data:`smcde.control.channels.RCOND_MIN`.
    rcond_b_reference : float
        The smallest rcond_1 of B (the plant's) along the reference.
    coupling_matrix : tuple of tuple of float
        max over the tube of |E_ij|, E = B B_hat^-1 - I (sampled).
    tube_bounded : bool
        Every channel's reaching is shown (a tube exists) and f, B, B_hat are finite in it.
    tube_converged : bool
        The fixed point on Delta was reached. When not (some Delta_i passed eta_i, or 30
        rounds), each ``uncertainty_bound`` is a lower bound (Delta only grows) and the
        bands and transients are not computed.
    tube_points : int
        Points at which the tube was sampled in the last round (the reference's samples
        not counted).
    tube_rounds : int
        Rounds of the fixed point on Delta.
    transient_saturates : bool
        v(0) or v along the predicted transients leaves the limits.
    transient_saturation_time : float or None
        First time it does (None: it does not).
    transient_saturation_input : int or None
        Which input (from 1).
    sampled_loop_radius : float
        Spectral radius of the held linear loop of all channels at Ts, at 24 samples of
        the reference (the largest).
    sampled_loop_stable : bool
        radius < 1.
    suggested_sample_time : float or None
        When unstable: half the largest sample time at which the radius is < 1 (None when
        stable, or when no sample time makes it stable).
    t, reference_demand, required_u : ndarray
        The sample times (N,), v_ref (N, m) and u_req with d = 0 (N, m) along the
        reference (not in :meth:`to_dict`).
    """

    classification: str
    feasible: bool
    verdict: str
    channels: tuple[ChannelFeasibility, ...]
    inputs: tuple[InputFeasibility, ...]
    undefined_fraction: float
    rcond_reference: float
    rcond_tube: float
    rcond_time: float
    b_hat_invertible: bool
    rcond_b_reference: float
    coupling_matrix: tuple[tuple[float, ...], ...]
    tube_bounded: bool
    tube_converged: bool
    tube_points: int
    tube_rounds: int
    transient_saturates: bool
    transient_saturation_time: float | None
    transient_saturation_input: int | None
    sampled_loop_radius: float
    sampled_loop_stable: bool
    suggested_sample_time: float | None
    t: NDArray[np.float64] = field(repr=False, compare=False)
    reference_demand: NDArray[np.float64] = field(repr=False, compare=False)
    required_u: NDArray[np.float64] = field(repr=False, compare=False)

    def to_dict(self) -> dict:
        """JSON-ready mapping of the scalar fields and the rows (no arrays; inf and NaN
        stay floats)."""
        skip = {"t", "reference_demand", "required_u"}
        out = {}
        for f in fields(self):
            if f.name in skip:
                continue
            value = getattr(self, f.name)
            out[f.name] = ([asdict(row) for row in value] if f.name in ("channels", "inputs")
                           else value)
        return out

    @property
    def headline(self) -> str:
        """The first sentence of the verdict."""
        first = self.verdict.split(". ")[0]
        return first if first.endswith(".") else first + "."
