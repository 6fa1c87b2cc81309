"""The uniform bounds of thesis chapter 4: how far the closed loop can stray from p_d.

Theorem 4.3.1 and its Corollaries 1-3 bound the tracking errors of the geometric
controller uniformly in time, from the vehicle, the gains, gamma1, gamma2, a_max (4.34)
and the certificate (Psi_bar, alpha_psi, V1_bar). The autotuner picks the gains that
make the bounds smallest (4.63), and the initial set (4.62) is where the guarantee
starts. Everything is numpy; the autotuner's scipy.optimize is imported on first use.

reference: the scalar formulas, as the thesis writes them
    c1_c2                   c1, c2 through gamma1, gamma2 (4.41)-(4.42), thesis 4.4.1
    v2_bar                  V2_bar (4.61)
    bound_L                 L(x, y, t) (4.49)-(4.51)
    bound_t_m               t_m, where L(x, y, .) peaks (4.57)
uniform_bounds: the reference implementation (explicit 6x6 matrices, numpy.linalg)
    UniformBounds           M'_1..W'_2 (4.37)-(4.40), beta, alpha_0..2 (4.52)-(4.55), L_u (4.56),
                            L_p, L_v, L_f (4.58)-(4.60), V2_bar (4.61), t_m (4.57)
    uniform_bounds          computes them for one gain choice
closed_form: the same figures in closed form, vectorised (for the autotuner)
    BoundProblem            the fixed data of (4.63)
    ClosedFormBounds        the figures, one entry per candidate; log of the objective (4.63)
    closed_form_bounds      computes them for many candidates at once
theorem_421: the older bound, for comparison
    Theorem421Bound         ||e_p||_max (4.14) and which conditions of Theorem 4.2.1 fail
    theorem_421_bound       computes it with the matrices of 4.2.3
lyapunov: the Lyapunov functions of Theorem 4.3.1
    V1, V2, V               (4.43)-(4.45) of tracking errors, with a UniformBounds' constants
    V1_from_arrays, V2_from_arrays, ew_energy   the same on plain arrays; e_w^T J e_w / 2 (4.36)
    ErrorsLike              what they read: e_p, e_v, e_R, e_w (2.17)-(2.20), Psi (2.39)
initial_set: the certified initial set (4.62) of Corollary 3
    InitialSetMargins, initial_set_margins, certified_initial   the test (4.62a-c), vectorised
    InitialSample, nominal_initial_state, initial_errors, sample_certified_initial_states   the sampler of 5.1.4
    ArmingGate, WEBOTS_GATE the arming thresholds (5.2; certified: ArmingGate.from_bounds)
    classify_position_errors    the picture of Figure 5.7
robust_gate: the arming gate under measurement noise (docs/loop_bounds.md section 12, G1-G9)
    RobustArmingGate            (4.62) for every true state within the gate estimate's error bounds (G3-G7)
    LoopArmingGate              the controller's gate: the robust one where it can hold (G8'), else the estimate's
    estimate_error_bounds, EstimateErrorBounds, HoverLimits, GATE_ESTIMATOR   the estimate's error bounds (G1, G2)
    kalman_state_error_gains, KalmanStateGains   the Kalman filter's position and velocity kernels (G1)
    psi_upper, desired_attitude_shift, robust_margins   the attitude lemmas (G4, G5) and the robust test
    gate_room, GateRoom, largest_gate_noise, require_gate_admissible, GATE_ROOM   room for the gate (G8, G9)
loop_bounds: the bounds of the loop as flown (docs/loop_bounds.md: Theorem 4.3.1 with bounded input errors)
    LoopBounds, loop_bounds     L_p', L_v', L_f', L'(x, y, t) of the sampled, delayed, noisy loop (the fixed point L23)
    loop_bounds_from_errors     the same for given input-error bounds (L5-L14); the thesis's at zero errors (L15)
    LoopNotAdmissible           the loop cannot be covered; names the limiting quantity and its largest admissible value
    largest_admissible, ADMISSIBLE_QUANTITIES, STRUCTURES   bisection on one loop quantity (L24); sqrt(V) or sqrt(V1)
loop_envelopes: the vocabulary (L2-L4)
    InputErrorBounds            delta_f, delta_tau term by term (with their persistent parts and decay rate)
    Env, ErrorEnvelopes         envelopes c + (s - c) e^{-mu t} and the ones behind an InputErrorBounds
    LyapunovNorms, lyapunov_norms   the norms of Theorem 4.3.1's matrices the loop bounds use (L5, L10, L19b)
loop_errors: the input errors on force and torque from the loop (L17-L22)
    input_error_bounds, Tube    delta_f, delta_tau for a tube of tracking-error bounds (default: the thesis's)
loop_closed_form, loop_fixed_point: the closed form L'(t) (L12-L13) and the fixed point (L23) behind loop_bounds
loop_linear, loop_linear_fixed: the linear comparison (structure "linear", section 10, L25-L33)
    LinearLoopBounds            its result: L_p', L_v', L_f', the time-varying L_p'(V1(0), t), e_R and e_w envelopes
    LinearKernels, linear_kernels   free responses and |impulse responses| of the linear error systems on a grid
loop_lifted, loop_lifted_bounds: the lifted sampled loop (structure "lifted", section 11, L34-L42)
    LiftedLoopBounds, lifted_loop_bounds   L_p', L_v', L_f', L_p'(V1(0), t) of the lifted loop (hold, latency,
                                estimator, firmware inside the dynamics); proven for a hover (the closure, L58-L66),
                                the linearised loop's bound only for a moving reference (remainder L38 open there)
    LiftedGains, lifted_gains   the l1 norms of its impulse responses per input symbol, tails, free responses
lifted_remainder: the hover remainder of the lifted loop, exactly (L43), and its lemmas (L44)-(L57.2)
    exact_remainders            force, rate and torque remainders of the firmware's loop against the lifted model
    torque_remainder_bound      (L52); force_remainder_bound (L46), rate_remainder_bound (L47), the yaw's (L53)-(L56)
    LiftedAxis, lifted_axes, LiftedTiming, lifted_timing, lifted_radius, LIFT_MARGIN   the model, its timing, stability
lifted_initial: the certified set's exact map into the lifted coordinates (L58)-(L61)
    initial_map_bounds, InitialMap  its distance from the linear map (L40), the yaw loop's initial state
lifted_closure: the closure of the hover remainder (L62)-(L66): a strict post-fixed point of the tube
    close_hover, HoverClosure   the closed tube, L_p', L_v', L_f', or Inadmissible naming the quantity
lifted_linear_tube: the linear tube (L40), (L41) shared by the lifted bound and the closure
loop_report: which bound covers the scenario's loop (the planner's margin rule)
    LoopMargin, margin_for_loop the tightest proven L_p' where admissible, else the ideal L_p, and which it is
loop_measurements: the loop's timing and estimators (L16, L20)
    MotionLimits                bounds on the trajectory's derivatives (from a trajectory or declared)
    CommandAges, command_ages   how old the measurement behind the applied command can be
    KalmanErrorGains, kalman_error_gains, RateFilterGains, rate_filter_gains   worst-case estimator errors (l1 norms)
autotune: gain autotuning (thesis 4.4, 4.63; imported on first use)
    METHODS, TuneResult, TuningObjective    the optimisers' names, the result, the batched objective
    multistart, dual_annealing_search, simulated_annealing (Algorithm 3), straightforward_objective
    GainBox, GainsObjective     the per-gain box (the seed's; for_loop: kw's edge lowered), a pluggable objective
    (the function ``autotune`` itself is ``quadsafe_ros.bounds.autotune.autotune``: the
    package's attribute of that name is the module)
hover_loop: (2.23) on (2.5)-(2.8) linearised about hover, per axis, as flown (beyond the thesis; on first use)
    loop_axes, LoopAxis             each axis's plant, what is measured (delayed, fresh), the controller
    linear_torque, kalman_gain      (2.23) / the firmware's Lee linearised; the estimator's steady-state gain
delay_margin: the sampled, delayed loop, lifted (beyond the thesis; scipy.linalg, on first use)
    spectral_radius                 the lifted loop's radius at a latency (< 1: stable)
    (the largest stable latency is ``quadsafe_ros.bounds.delay_margin.delay_margin``: the package's
    attribute of that name is the module, as for ``autotune``)
    sampled_loop, SampledLoop, AxisLoop     the lifted model per axis (x-pitch, y-roll, yaw, z)
loop_tuning: tuning for the loop as flown, (4.63) subject to a delay margin (scipy.optimize, on first use)
    tune_for_loop, NoAdmissibleGainsError, LoopObjective, MarginConstraint, loop_bounds_available
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from quadsafe_ros.bounds.closed_form import BoundProblem, ClosedFormBounds, closed_form_bounds
from quadsafe_ros.bounds.initial_set import (
    WEBOTS_GATE,
    ArmingGate,
    InitialSample,
    InitialSetMargins,
    certified_initial,
    classify_position_errors,
    initial_errors,
    initial_set_margins,
    nominal_initial_state,
    sample_certified_initial_states,
)
from quadsafe_ros.bounds.lifted_closure import HoverClosure, close_hover
from quadsafe_ros.bounds.lifted_initial import InitialMap, initial_map_bounds
from quadsafe_ros.bounds.lifted_remainder import (
    exact_remainders,
    force_remainder_bound,
    rate_remainder_bound,
    torque_remainder_bound,
)
from quadsafe_ros.bounds.loop_bounds import (
    ADMISSIBLE_QUANTITIES,
    STRUCTURES,
    LoopBounds,
    LoopNotAdmissible,
    largest_admissible,
    loop_bounds,
    loop_bounds_from_errors,
)
from quadsafe_ros.bounds.loop_envelopes import Env, ErrorEnvelopes, InputErrorBounds, LyapunovNorms, lyapunov_norms
from quadsafe_ros.bounds.loop_errors import Tube, input_error_bounds
from quadsafe_ros.bounds.loop_lifted import (
    LIFT_MARGIN,
    LiftedAxis,
    LiftedGains,
    LiftedTiming,
    lifted_axes,
    lifted_gains,
    lifted_radius,
    lifted_timing,
)
from quadsafe_ros.bounds.loop_lifted_bounds import LiftedLoopBounds, lifted_loop_bounds
from quadsafe_ros.bounds.loop_linear import LinearKernels, linear_kernels
from quadsafe_ros.bounds.loop_linear_fixed import LinearLoopBounds
from quadsafe_ros.bounds.loop_measurements import (
    CommandAges,
    KalmanErrorGains,
    MotionLimits,
    RateFilterGains,
    command_ages,
    kalman_error_gains,
    rate_filter_gains,
)
from quadsafe_ros.bounds.loop_report import LoopMargin, margin_for_loop
from quadsafe_ros.bounds.lyapunov import V1, V2, ErrorsLike, V, V1_from_arrays, V2_from_arrays, ew_energy
from quadsafe_ros.bounds.reference import bound_L, bound_t_m, c1_c2, v2_bar
from quadsafe_ros.bounds.robust_gate import (
    GATE_ESTIMATOR,
    GATE_ROOM,
    EstimateErrorBounds,
    GateRoom,
    HoverLimits,
    KalmanStateGains,
    LoopArmingGate,
    RobustArmingGate,
    desired_attitude_shift,
    estimate_error_bounds,
    gate_room,
    kalman_state_error_gains,
    largest_gate_noise,
    psi_upper,
    require_gate_admissible,
    robust_margins,
)
from quadsafe_ros.bounds.theorem_421 import Theorem421Bound, theorem_421_bound
from quadsafe_ros.bounds.uniform_bounds import UniformBounds, uniform_bounds
from quadsafe_ros.lazy import lazy_exports

if TYPE_CHECKING:
    from quadsafe_ros.bounds.autotune import (
        METHODS,
        GainBox,
        GainsObjective,
        TuneResult,
        TuningObjective,
        dual_annealing_search,
        multistart,
        simulated_annealing,
        straightforward_objective,
    )
    from quadsafe_ros.bounds.delay_margin import AxisLoop, SampledLoop, sampled_loop, spectral_radius
    from quadsafe_ros.bounds.hover_loop import LoopAxis, kalman_gain, linear_torque, loop_axes
    from quadsafe_ros.bounds.loop_tuning import (
        LoopObjective,
        MarginConstraint,
        NoAdmissibleGainsError,
        loop_bounds_available,
        tune_for_loop,
    )

# Names re-exported on first access (PEP 562): autotune and loop_tuning import scipy.optimize
# (~0.7 s), delay_margin scipy.linalg (~0.3 s), which the nodes that only read bounds
# (controller, monitor) never need.
_AUTOTUNE = (
    "METHODS",
    "GainBox",
    "GainsObjective",
    "TuneResult",
    "TuningObjective",
    "multistart",
    "dual_annealing_search",
    "simulated_annealing",
    "straightforward_objective",
)
_HOVER_LOOP = ("loop_axes", "LoopAxis", "linear_torque", "kalman_gain")
_DELAY_MARGIN = ("spectral_radius", "sampled_loop", "SampledLoop", "AxisLoop")
_LOOP_TUNING = ("tune_for_loop", "NoAdmissibleGainsError", "LoopObjective", "MarginConstraint", "loop_bounds_available")
_LAZY = {
    **{name: "quadsafe_ros.bounds.autotune" for name in _AUTOTUNE},
    **{name: "quadsafe_ros.bounds.hover_loop" for name in _HOVER_LOOP},
    **{name: "quadsafe_ros.bounds.delay_margin" for name in _DELAY_MARGIN},
    **{name: "quadsafe_ros.bounds.loop_tuning" for name in _LOOP_TUNING},
}

__all__ = [
    # reference
    "c1_c2",
    "v2_bar",
    "bound_L",
    "bound_t_m",
    # uniform_bounds
    "UniformBounds",
    "uniform_bounds",
    # closed_form
    "BoundProblem",
    "ClosedFormBounds",
    "closed_form_bounds",
    # theorem_421
    "Theorem421Bound",
    "theorem_421_bound",
    # lyapunov
    "V1",
    "V2",
    "V",
    "V1_from_arrays",
    "V2_from_arrays",
    "ew_energy",
    "ErrorsLike",
    # initial_set
    "InitialSetMargins",
    "initial_set_margins",
    "certified_initial",
    "InitialSample",
    "nominal_initial_state",
    "initial_errors",
    "sample_certified_initial_states",
    "ArmingGate",
    "WEBOTS_GATE",
    "classify_position_errors",
    # robust_gate
    "RobustArmingGate",
    "LoopArmingGate",
    "estimate_error_bounds",
    "EstimateErrorBounds",
    "HoverLimits",
    "GATE_ESTIMATOR",
    "kalman_state_error_gains",
    "KalmanStateGains",
    "psi_upper",
    "desired_attitude_shift",
    "robust_margins",
    "gate_room",
    "GateRoom",
    "largest_gate_noise",
    "require_gate_admissible",
    "GATE_ROOM",
    # loop_bounds
    "LoopBounds",
    "loop_bounds",
    "loop_bounds_from_errors",
    "LoopNotAdmissible",
    "largest_admissible",
    "ADMISSIBLE_QUANTITIES",
    "STRUCTURES",
    # loop_linear, loop_linear_fixed
    "LinearLoopBounds",
    "LinearKernels",
    "linear_kernels",
    "LoopMargin",
    "margin_for_loop",
    # loop_lifted, loop_lifted_bounds
    "LiftedLoopBounds",
    "lifted_loop_bounds",
    "LiftedGains",
    "lifted_gains",
    "LiftedAxis",
    "lifted_axes",
    "LiftedTiming",
    "lifted_timing",
    "lifted_radius",
    "LIFT_MARGIN",
    # lifted_initial, lifted_closure
    "InitialMap",
    "initial_map_bounds",
    "HoverClosure",
    "close_hover",
    # lifted_remainder
    "exact_remainders",
    "force_remainder_bound",
    "rate_remainder_bound",
    "torque_remainder_bound",
    # loop_envelopes
    "InputErrorBounds",
    "Env",
    "ErrorEnvelopes",
    "LyapunovNorms",
    "lyapunov_norms",
    # loop_errors
    "input_error_bounds",
    "Tube",
    # loop_measurements
    "MotionLimits",
    "CommandAges",
    "command_ages",
    "KalmanErrorGains",
    "kalman_error_gains",
    "RateFilterGains",
    "rate_filter_gains",
    # autotune (lazy)
    "METHODS",
    "GainBox",
    "GainsObjective",
    "TuneResult",
    "TuningObjective",
    "multistart",
    "dual_annealing_search",
    "simulated_annealing",
    "straightforward_objective",
    # hover_loop (lazy)
    "loop_axes",
    "LoopAxis",
    "linear_torque",
    "kalman_gain",
    # delay_margin (lazy)
    "spectral_radius",
    "sampled_loop",
    "SampledLoop",
    "AxisLoop",
    # loop_tuning (lazy)
    "tune_for_loop",
    "NoAdmissibleGainsError",
    "LoopObjective",
    "MarginConstraint",
    "loop_bounds_available",
]


__getattr__, __dir__ = lazy_exports(__name__, globals(), _LAZY, __all__)
