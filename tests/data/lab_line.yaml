# Test scenario (tests/node_harness.py): the lab's vehicle, start and loop in a larger room
# with the pillar moved behind the target, the target next to the start, and v_max, a_max
# raised (seed gains: L_p = 0.3996 m), so that the harness's short straight lines (line_trajectory: from the start to within 0.3 m of it in 2-3 s) are verified plans
# (planning.verifier.verify_curve), as the controller and the monitor require of every
# trajectory they fly.
# The lab reach-avoid task of thesis 5.3.1 (Figure 5.11): a small flight room with one pillar,
# flown with a Crazyflie 2.1, Optitrack motion capture and the gains of thesis 5.1.2.
# Units: metres, seconds, kg. Boxes are closed axis-aligned boxes [[lower, upper]]; the planner
# inflates the obstacles and shrinks the domain and the target by p_safe = L_p (eqs 3.1-3.4).
#
# With the seed's L_p = 0.2589 m the shrunk target is only about 8 cm wide
# ([0.459, 0.541] x [0.459, 0.541] x [1.159, 1.241]); a margin above 0.3 m empties it.

name: lab_line

# Operating domain X_o: the flight volume [-1, 1] x [-1, 1] x [0, 1.5].
domain: {lower: [-2.0, -2.0, 0.0], upper: [2.0, 2.0, 2.5]}

# The vehicle is first commanded to hover here.
start: [-0.5, -0.5, 1.0]

# Target set X_t.
target: {lower: [-1.5, -1.5, 0.5], upper: [0.3, 0.1, 2.0]}

# Unsafe set X_u: one floor-to-ceiling pillar between the start and the target.
obstacles:
  - {lower: [0.5, 0.5, 0.0], upper: [0.7, 0.7, 1.5]}

# Crazyflie 2.1 (thesis 5.1).
vehicle:
  mass: 0.033
  inertia: [2.31e-5, 2.31e-5, 4.125e-5]

# "Under the same parameters mentioned in Section 5.1.2": limits, initial set and gain box
# as in the seed's scenario.
limits:
  v_max: [2.0, 2.0, 2.0]
  a_max: [4.0, 4.0, 11.0]

initial_set:
  psi_bar: 0.005
  alpha_psi: 0.4
  V1_bar: 1.0e-4

# The loop as it is flown (not in the thesis): mocap and setpoints at 100 Hz over the Crazyradio,
# 20 ms worst pose-to-motor latency, 0.5 mm / 2 mrad mocap errors, the firmware's Lee controller
# onboard at 500 Hz with gyro rates (the hardware default, README "Flying a real Crazyflie").
loop:
  control_rate: 100.0
  pose_rate: 100.0
  latency: 0.020
  position_noise: 0.0005
  attitude_noise: 0.002
  rate_source: gyro
  gyro_noise: 0.01
  mode: onboard

# `quadsafe tune` tunes for the loop as flown (the loop: section): it asks of the gains a delay margin
# of 1.5 x loop.latency (the lifted sampled loop stable up to that latency, bounds/delay_margin.py) and
# searches this box with kw's lower edge lowered to 1e-4 N m s (GainBox.for_loop): where mocap-estimated
# rates make the margin bind, kw sat on 0.001 in every solution, and attitude damping against the delay
# is what the margin constraint now measures, not the box; at kw = 1e-4 the attitude loop is still damped
# (zeta = kw / (2 sqrt(kR J_xx)) = 0.33 at the box's softest kR). `quadsafe tune --box seed` searches the
# box below as it is (the thesis's figures).
tuning:
  gain_lower: 0.001
  gain_upper: 0.05
  weights: [1.0, 0.0, 0.0]

planner:
  alpha: 0.9
  max_vertices: 400
  c_sample: 0.9
  seed: 0

# The thesis does not give T0 for the lab; the room is about 1/3 the size of the seed's domain,
# so the initial horizon is scaled down (Algorithm 2 grows it by alpha_T until the LP is feasible).
trajectory:
  control_points: 15
  T0: 20.0
  alpha_T: 1.1
