# The seed's reach-avoid scenario: thesis 5.1.1-5.1.3 (Figure 5.1), with the obstacle list
# the thesis's authors used (../shared/reference/seed-facts.md). Units: metres, seconds, kg.
#
# Boxes are closed axis-aligned boxes [[lower, upper]] (thesis 3.1.2). The planner inflates the
# obstacles and shrinks the domain and the target by the certified margin p_safe = L_p
# (eqs 3.1-3.4), so the boxes below are the physical ones, not the inflated ones.
# Every optional section below repeats the built-in defaults (the seed's values).

name: seed_5m

# Operating domain X_o: a 5 m cube.
domain: {lower: [0, 0, 0], upper: [5, 5, 5]}

# Nominal initial position p_0 (the vehicle hovers here before tracking starts).
start: [0.5, 0.5, 1.0]

# Target set X_t: the top corner cube.
target: {lower: [4, 4, 4], upper: [5, 5, 5]}

# Unsafe set X_u: union of these boxes. The thesis text says "ten hyper-rectangles"; the
# authors' code has eleven, the first being a zero-width pole on the domain's y = 5 face, which
# only matters once inflated by the margin.
obstacles:
  - {lower: [4.0, 5.0, 0.0], upper: [4.0, 5.0, 3.0]}    # zero-width pole
  - {lower: [4.5, 3.5, 0.0], upper: [5.0, 4.0, 4.5]}
  - {lower: [1.5, 0.0, 3.0], upper: [2.5, 1.0, 5.0]}
  - {lower: [0.0, 4.0, 0.0], upper: [2.0, 5.0, 3.0]}
  - {lower: [2.0, 3.0, 2.0], upper: [4.0, 4.0, 5.0]}
  - {lower: [3.0, 4.0, 0.0], upper: [3.5, 5.0, 5.0]}
  - {lower: [3.5, 0.0, 0.5], upper: [4.0, 2.5, 3.0]}
  - {lower: [2.5, 1.0, 1.5], upper: [3.0, 1.5, 5.0]}
  - {lower: [2.5, 2.5, 2.0], upper: [3.0, 3.0, 5.0]}
  - {lower: [1.0, 1.0, 0.0], upper: [1.5, 1.5, 5.0]}
  - {lower: [1.0, 2.0, 0.0], upper: [2.0, 3.0, 2.0]}

# Crazyflie 2.1 (thesis 5.1): mass (kg) and the diagonal of the inertia J (kg m^2).
vehicle:
  mass: 0.033
  inertia: [2.31e-5, 2.31e-5, 4.125e-5]

# Thesis 5.1.1: componentwise speed limit (m/s) and bound on |g e3 + p_dd| (m/s^2).
limits:
  v_max: [1.0, 1.0, 1.0]
  a_max: [0.1, 0.1, 9.9]

# Certificate parameters of Theorem 4.3.1 / Corollary 3 (thesis 5.1.1).
initial_set:
  psi_bar: 0.005
  alpha_psi: 0.4
  V1_bar: 1.0e-4

# Gain autotuning (4.63), thesis 5.1.2: every gain in [gain_lower, gain_upper]; the objective
# is w1 L_p + w2 L_v + w3 L_f (the thesis minimises L_p alone). The optimiser is the project's
# default (the thesis used MATLAB's simulated annealing).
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

# Modified RRT, Algorithm 1 (thesis 5.1.3): alpha of the safe box, N_sample (max vertices),
# C_sample (fraction of uniform samples before goal-biased sampling), random seed.
planner:
  alpha: 0.9
  max_vertices: 400
  c_sample: 0.9
  seed: 0

# Piecewise Bezier trajectory, Algorithm 2 (thesis 5.1.3): control points per segment,
# initial time horizon T0 (s) and its growth factor alpha_T.
trajectory:
  control_points: 15
  T0: 100.0
  alpha_T: 1.1
