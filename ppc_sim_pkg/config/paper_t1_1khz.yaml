# The paper's T1 case retuned for the live loop at 1 kHz: rho_inf = 1e-2 m, Kv = 60 N s/m and k_eps = 0.05, so that the
# funnel holds with commands applied up to 3 periods late (ppc-check --delay 2: holds down to 0.70 rho_inf; ppc-simulate
# --delay 1, 2 and 3: held 10 s). These are the built-in defaults.
# Why: rho_inf 1e-4 -> 1e-2 m makes the funnel's end holdable at 1 kHz at all. A live loop on an ordinary machine answers
# 0.3-0.6 ms after a state, and a few percent of its commands arrive a period or more late (measured: 3-6 % of the
# periods on the 2-vCPU VM), so the set must hold well beyond one period: k_eps 0.8 -> 0.05 (the transformed-error
# stiffness 16 k_eps/rho^2 is what a delayed sampled loop cannot follow) and Kv 120 -> 60 (damping a delayed loop cannot
# apply in time destabilises it: Kv 120 is lost at 2 periods). With M = 0 T1 settles at e = rho_inf/2 whatever k_eps is,
# so the final error stays 4.8 mm. Kp, KI, M, beta, rho_0, l: the paper's.
# One file configures both nodes; give the same file to both:
#   ros2 run ppc_sim_pkg sim_node --ros-args --params-file config/paper_t1_1khz.yaml
#   ros2 run ppc_controller_pkg controller_node --ros-args --params-file config/paper_t1_1khz.yaml
# ppc_scenario is read by ppc-simulate, ppc-check and the demo (the goal they publish); nodes ignore it.
ppc_sim:
  ros__parameters:
    rate_hz: 1000.0
    mode: realtime              # realtime | lockstep
    integrator: rk4             # rk4 | euler
    integrator_step: 0.001      # [s], largest plant step; a period is split evenly
    initial_position: [0.3, 0.35, 0.3]   # X(0) [m] in base_link, solved on the elbow branch
    initial_joint_positions: []          # [rad]; overrides initial_position when given
    elbow: up                   # up | down
    disturbance: paper          # off | paper | scaled
    disturbance_scale: 1.0
    command_timeout: 0.05       # [s], zero torque after this long without a valid command
ppc_controller:
  ros__parameters:
    transformation: T1
    M: 0.0
    beta: 0.0
    Kp: [170.0, 170.0, 170.0]
    Kv: [60.0, 60.0, 60.0]
    KI: [10.0, 10.0, 10.0]
    k_eps: 0.05
    rho_0: 0.2
    rho_inf: 0.01
    l: 2.0
    base_frame: base_link
ppc_scenario:
  ros__parameters:
    goal_position: [0.2, 0.25, 0.2]      # X_d [m] in base_link
    duration: 10.0                       # [s] of simulated time
