# The paper's T2 case retuned for the live loop at 1 kHz: rho_inf = 1e-2 m, Kp/KI scaled by 0.75, Kv = 100 N s/m and
# k_eps = 0.005, so that the funnel holds with commands applied up to 2 periods late (ppc-check --delay 2: holds down to
# 0.70 rho_inf; ppc-simulate --delay 1 and 2: held 10 s; at 3 periods it is lost).
# Why: a live loop on an ordinary machine answers 0.3-0.6 ms after a state and a few percent of its commands arrive a
# period or more late, so the set must hold well beyond one period. One period late the paper's Kv = 200 N s/m is
# unstable near the goal for every rho (the limit is about 192); at two periods even 150 is. T2's stiffness
# k_eps ((1+M)/M)^2 / rho^2 = 121 k_eps/rho^2 then limits the delay: k_eps 0.25 -> 0.005 keeps the funnel's end at 1 cm.
# The cost: a softer spring at the goal, final |e| 3.3e-4 m instead of 1e-5 m at 10 s. M, beta, rho_0, l: the paper's.
# One file configures both nodes; give the same file to both:
#   ros2 run ppc_sim_pkg sim_node --ros-args --params-file config/paper_t2_1khz.yaml
#   ros2 run ppc_controller_pkg controller_node --ros-args --params-file config/paper_t2_1khz.yaml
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
    transformation: T2
    M: 0.1
    beta: 0.1
    Kp: [75.0, 75.0, 75.0]
    Kv: [100.0, 100.0, 100.0]
    KI: [7.5, 7.5, 7.5]
    k_eps: 0.005
    rho_0: 0.2
    rho_inf: 0.01
    l: 2.0
    base_frame: base_link
ppc_scenario:
  ros__parameters:
    goal_position: [0.2, 0.25, 0.2]      # X_d [m] in base_link
    duration: 10.0                       # [s] of simulated time
