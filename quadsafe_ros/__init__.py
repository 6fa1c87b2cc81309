"""quadsafe_ros: formally guaranteed reach-avoid flight for Crazyflie quadrotors.

The map of the package. The core (numpy, scipy, cvxpy; no ROS) is one folder per
chapter of the thesis; each folder's ``__init__`` lists its public names and re-exports
them, so ``from quadsafe_ros.bounds import uniform_bounds`` works as well as the full
module path.

The core, in the thesis's order
    geometry/       SO(3), batched 3-vectors, boxes, frame changes          (2.2, 3.1.2, app. A)
    trajectories/   the flat-output contract, Bezier curves, reference curves (2.5, 3.2)
    model/          vehicle, state, dynamics, flatness, motor mixing and PWM (2.1-2.2, 2.5, 5.3.3)
    control/        gains, tracking errors, the geometric controller, estimators,
                    the pose filter and the supervisor                     (2.3-2.4, 5.2)
                    (operator go / abort / emergency, liveness: issue 12)
    bounds/         chapter 4: the reference formulas, uniform bounds (Theorem 4.3.1,
                    Corollaries 1-3), their closed form, Theorem 4.2.1, the Lyapunov
                    functions, the certified initial set and the autotuning (4.63)
    sim/            integrators on SO(3), the batched closed loop, the rigid-body sim
                    with ground contact, the mocap measurement model and the gyro (2.5-2.8)
    planning/       chapter 3: safe tube (Algorithm 1), Bezier LP (Algorithm 2), the
                    time search, the pipeline and the independent verifier; a fleet's
                    tubes kept apart by the summed margins, and its independent check
    validation/     the Monte Carlo certificate (5.1.4-5.1.5) and the mission verdict of
                    a recorded flight (and the closest approach of two vehicles)
    files/          scenario, roster (several vehicles), GAINS.json, PLAN.json and the one
                    atomic JSON writer
    crazyflie/      the firmware's side: ctrlLee gain mapping, full-state setpoint packing,
                    the onboard loop (firmware Lee on a gyro and extpose) for the SIL
Shared by every layer
    errors          QuadsafeError, ParameterError (the field and the problem)
    values          the ``Array`` alias and the one number/vector validator
    parameters      plain-data parameters of the method (limits, initial set, tuning,
                    planner, trajectory) as a scenario's sections hold them
Above the core (each layer imports only from the layers listed before it)
    transport/      the ROS 2 interface: Protocols, guards, the factory of the two
                    backends (rclpy, Cyclone DDS), messages, bags, clock, QoS, parameters
    plots/          matplotlib figures of plans, certificates and flights
    cli/            the ``quadsafe`` command (demo, tune, plan, verify, certify, sil, report, bag, node)
The node packages beside this one (``planner_node``, ``sim_node``, ``controller_node``,
``monitor_node``, ``mocap_bridge``, ``crazyflie_link``) hold wiring only: parameters,
topics and timers around these functions. ``tests/test_layers.py`` checks the rule.
"""

__version__ = "0.1.0"
