# The paper's T1 case exactly (Section IV). Holds its funnel in continuous time only: a 1 kHz loop leaves it at about 1.9 s (ppc-check says so beforehand).
# One file configures both nodes; give the same file to both:
#   ros2 run ppc_sim_pkg sim_node --ros-args --params-file config/paper_t1.yaml
#   ros2 run ppc_controller_pkg controller_node --ros-args --params-file config/paper_t1.yaml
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
    Kv: [120.0, 120.0, 120.0]
    KI: [10.0, 10.0, 10.0]
    k_eps: 0.8
    rho_0: 0.2
    rho_inf: 1.0e-4
    l: 2.0
    base_frame: base_link
ppc_scenario:
  ros__parameters:
    goal_position: [0.2, 0.25, 0.2]      # X_d [m] in base_link
    duration: 10.0                       # [s] of simulated time
