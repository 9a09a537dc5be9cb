"""The result of :func:`smcde.analysis.feasibility.feasibility_report` (its fields are the
``feasibility`` entry of ``metrics.json``: names are kept, new ones are added)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

__all__ = ["FeasibilityReport"]


@dataclass(frozen=True)
class FeasibilityReport:
    """What exact tracking needs from the actuator, and the law's sufficient conditions.

    Attributes
    ----------
    disturbance_bound, disturbance_bound_source, max_abs_disturbance
        D, where it came from (``"scenario"`` or ``"max |d| over the run"``), and
        max |d(t)| of the scenario's own d over the run.
    disturbance_bound_understated : bool
        d(t) exceeds the stated D somewhere.
    authority, authority_exceeds_disturbance
        |b| min(u_max, -u_min) and whether it exceeds D (informational only).
    peak_required_u, required_exceeds_limit_fraction
        max |u_req| over t and d in [-D, D]; share of samples where that need leaves
        [u_min, u_max] (either side).
    required_u_min, required_u_max : float
        Range of the worst-case need u_req over the run.
    required_above_u_max_fraction, required_below_u_min_fraction : float
        Share of samples where the need exceeds u_max, falls below u_min.
    peak_required_u_actual, actual_exceeds_limit_fraction
        The same with the scenario's actual d(t).
    undefined_fraction : float
        Share of samples where f(y_d, t) or f_hat(y_d, t) is not finite.
    eta_covers_disturbance, eta_covers_mismatch : bool
        eta >= D; eta >= D + |b - b_hat| max|u|.
    f_mismatch, b_mismatch_term, uncertainty_bound : float
        max |f - f_hat| along the reference; |b - b_hat| max(u_max, -u_min); their sum
        with D, Delta.
    eta_covers_uncertainty : bool
        eta >= Delta (condition 2).
    sign_matches : bool
        sign(b_hat) = sign(b).
    switching_demand : float
        eta / |b_hat|.
    manifold_control_min, manifold_control_max, peak_nominal_control : float
        Range and peak |.| of the full v on the quasi-sliding band along the reference
        (NaN when the band is unbounded).
    band_control_terms : float
        The largest share of that demand due to the band's -c_i e^(i), f_hat and k s
        terms (already included in the range).
    manifold_headroom : float
        Distance of that range to the nearer limit (negative: outside).
    switching_fits : bool
        The range lies inside [u_min, u_max] (condition 3).
    initial_sliding_variable, initial_control : float
        s(0) and v(0) of Eq. 14 (lambda(0) = 0).
    peak_transient_control : float
        max |v| along the predicted transients.
    transient_saturation_time : float or None
        First time the predicted v leaves the limits (None: it does not).
    transient_saturates : bool
    compensator : bool
        ``controller.compensation`` is not ``"none"``.
    saturation_recovery_guaranteed : bool
        Condition 4: no predicted saturation, or the compensator with n <= 2 and
        positive headroom.
    reaching_time : float
        Worst-case time for |s| to come down from |s(0)| to the reaching level
        max(2 |s|_band, mu / (2 ||1/c(p)||_1)) (inf: never).
    predicted_time_to_accuracy : float or None
        Predicted time after which |e| + the band bound <= mu (None: not in the run, or
        the predicted transient saturates, whose recovery time is not bounded).
    reaching_fits : bool
        Condition 5: ``predicted_time_to_accuracy <= t_final / 2`` (False when the
        predicted transient saturates).
    quasi_sliding_band, band_error_bound : float
        |s| bound of the sampled law and ||1/c(p)||_1 times it.
    sample_time_fits : bool
        Condition 6: band_error_bound <= mu.
    sensing_exact, sensing_observer, measurement_noise : bool, str, tuple of float
        The law sees the exact state (no ``[sensor]``, or an exact full-state one); the
        observer; sqrt(noise_std^2 + quantization^2 / 12) per measured channel.
    sensing_s_error, sensing_s_error_bounded, sensed_band_error_bound : float or None, bool
        The bound on |sum c_i (x_hat_i - x_i)| from the sensor alone (None: not predicted, for a
        model-based observer or a delay), whether it always holds (no Gaussian part,
        which is counted at 3 sigma), and ||1/c(p)||_1 (band + that)
        (:mod:`smcde.analysis.feasibility_sensing`).
    sensing_fits : bool
        Condition 7: the exact state, or a bound that always holds with
        sensed_band_error_bound <= mu.
    f_mismatch_transient, transient_tube_radius, transient_tube_bounded : float, tuple, bool
        max |f - f_hat| over the tube the predicted transient can reach, the tube's
        largest radius per state, and whether a consistent tube exists
        (:mod:`smcde.analysis.feasibility_tube`); Delta (``uncertainty_bound``) uses the
        larger of this and ``f_mismatch``.
    mismatch_depends_on_state : bool
        f - f_hat depends on x: while the input saturates (lambda moves the state off
        the tube) it is not bounded, so condition 4 needs an unsaturated transient.
    sampled_loop_radius, c1_sample_time, sampled_loop_stable : float, float, bool
        Condition 8: the spectral radius of the held surface dynamics at Ts, c_1 Ts, and
        radius < 1 (:mod:`smcde.analysis.feasibility_sampled`).
    suggested_sample_time, suggested_c : float or None, tuple or None
        When unstable: half the largest stable Ts, or c with its roots slowed to half the
        largest stable factor.
    disturbance_bound_limit : float
        The largest D for which exact tracking fits the limits (0: not even d = 0).
    required_u_actual_min, required_u_actual_max : float
        Range of u_req with the scenario's own d(t).
    predicted_saturated_fraction : float or None
        Super-twisting: the largest share of predicted samples with v outside the limits
        (None for law ``"smc"``).
    windup_risk : bool
        Super-twisting: a saturated predicted transient meets the integral w without
        ``clamping``.
    classification : str
        ``"FEASIBLE"``, ``"NOT GUARANTEED"`` or ``"INFEASIBLE"``.
    feasible : bool
        classification == "FEASIBLE".
    verdict : str
        The classification, then one sentence per finding.
    """

    disturbance_bound: float
    disturbance_bound_source: str
    max_abs_disturbance: float
    disturbance_bound_understated: bool
    authority: float
    authority_exceeds_disturbance: bool
    peak_required_u: float
    required_exceeds_limit_fraction: float
    peak_required_u_actual: float
    actual_exceeds_limit_fraction: float
    undefined_fraction: float
    eta_covers_disturbance: bool
    sign_matches: bool
    eta_covers_mismatch: bool
    switching_demand: float
    peak_nominal_control: float
    switching_fits: bool
    feasible: bool
    verdict: str
    required_u_min: float
    required_u_max: float
    required_above_u_max_fraction: float
    required_below_u_min_fraction: float
    f_mismatch: float
    b_mismatch_term: float
    uncertainty_bound: float
    eta_covers_uncertainty: bool
    manifold_control_min: float
    manifold_control_max: float
    band_control_terms: float
    manifold_headroom: float
    initial_sliding_variable: float
    initial_control: float
    peak_transient_control: float
    transient_saturation_time: float | None
    transient_saturates: bool
    compensator: bool
    saturation_recovery_guaranteed: bool
    reaching_time: float
    predicted_time_to_accuracy: float | None
    reaching_fits: bool
    quasi_sliding_band: float
    band_error_bound: float
    sample_time_fits: bool
    classification: str
    law: str = "smc"
    transient_saturation_side: str | None = None
    super_twisting_rate_bound: float = math.nan
    super_twisting_gain_condition: bool = False
    sensing_exact: bool = True
    sensing_observer: str = "none"
    measurement_noise: tuple[float, ...] = ()
    sensing_s_error: float | None = 0.0
    sensing_s_error_bounded: bool = True
    sensed_band_error_bound: float | None = None
    sensing_fits: bool = True
    f_mismatch_transient: float = 0.0
    transient_tube_radius: tuple[float, ...] = ()
    transient_tube_bounded: bool = True
    mismatch_depends_on_state: bool = False
    sampled_loop_radius: float = 0.0
    c1_sample_time: float = 0.0
    sampled_loop_stable: bool = True
    suggested_sample_time: float | None = None
    suggested_c: tuple[float, ...] | None = None
    disturbance_bound_limit: float = math.nan
    required_u_actual_min: float = math.nan
    required_u_actual_max: float = math.nan
    predicted_saturated_fraction: float | None = None
    windup_risk: bool = False

    def to_dict(self) -> dict:
        """JSON-ready mapping (the ``feasibility`` entry of ``metrics.json``)."""
        return asdict(self)

    @property
    def headline(self) -> str:
        """The first sentence of the verdict."""
        first = self.verdict.split(". ")[0]
        return first if first.endswith(".") else first + "."
