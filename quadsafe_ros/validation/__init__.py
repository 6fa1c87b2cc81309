"""Validation (thesis 5.1.4-5.1.5 and the flights): does the guarantee hold where it is claimed?

Monte Carlo certificate (:mod:`~quadsafe_ros.validation.monte_carlo`)
    certify                                   runs from the certified initial set along a plan,
                                              every sample checked against L_p, L_v, L_f, L(t);
                                              the thesis's ideal loop, or the loop as flown (``loop``)
The certificate's record (:mod:`~quadsafe_ros.validation.certificate`)
    Certificate, CertificateSeries, CheckedBounds   per-run ratios, worst ratio and conservatism, CERT.json
    check_assumptions, AssumptionReport, CHECKS     the theorem's hypotheses on the trajectory
The checks of the loop as flown (:mod:`~quadsafe_ros.validation.loop_checks`)
    LoopBoundsLike, IdealLoopBounds, LOOP_CHECKS    what a loop certificate checks against
Live bound check (:mod:`~quadsafe_ros.validation.bound_check`)
    BoundCheck, SampleVerdict, InitialValues, BoundsLike   each tracking sample against L_p, L_v and (4.48)
Received trajectories (:mod:`~quadsafe_ros.validation.received_plan`)
    accept_trajectory, size_refusal, PlanLimits, Accepted, Refused, MAX_RECEIVED_SEGMENTS
                                              only a verified trajectory flies, and only before the flight
Mission verdict of a flown mission (:mod:`~quadsafe_ros.validation.flight_verdict`)
    summarize, MissionSummary, Mission, FlightLog, format_summary, box_distances
                                              reach-avoid verdict of any recorded flight (SIL or hardware)
Between the vehicles of a fleet (:mod:`~quadsafe_ros.validation.fleet_verdict`)
    closest_approach, Approach, format_approach   how close two recorded vehicles came, against the clearance
"""

from quadsafe_ros.validation.bound_check import BoundCheck, BoundsLike, InitialValues, SampleVerdict
from quadsafe_ros.validation.certificate import (
    CHECKS,
    AssumptionReport,
    Certificate,
    CertificateSeries,
    CheckedBounds,
    check_assumptions,
)
from quadsafe_ros.validation.fleet_verdict import Approach, closest_approach, format_approach
from quadsafe_ros.validation.flight_verdict import (
    FlightLog,
    Mission,
    MissionSummary,
    box_distances,
    format_summary,
    summarize,
)
from quadsafe_ros.validation.loop_checks import LOOP_CHECKS, IdealLoopBounds, LoopBoundsLike
from quadsafe_ros.validation.monte_carlo import certify
from quadsafe_ros.validation.received_plan import (
    MAX_RECEIVED_SEGMENTS,
    Accepted,
    PlanLimits,
    Refused,
    accept_trajectory,
    size_refusal,
)

__all__ = [
    "MAX_RECEIVED_SEGMENTS",
    "Accepted",
    "PlanLimits",
    "Refused",
    "accept_trajectory",
    "size_refusal",
    "BoundCheck",
    "BoundsLike",
    "InitialValues",
    "SampleVerdict",
    "CHECKS",
    "AssumptionReport",
    "Certificate",
    "CertificateSeries",
    "CheckedBounds",
    "IdealLoopBounds",
    "LOOP_CHECKS",
    "LoopBoundsLike",
    "Approach",
    "closest_approach",
    "format_approach",
    "FlightLog",
    "Mission",
    "MissionSummary",
    "box_distances",
    "certify",
    "check_assumptions",
    "format_summary",
    "summarize",
]
