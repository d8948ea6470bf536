# Tuned by ppc-tune from config/paper_t1_1khz.yaml on 2026-12-24 08:11 UTC, for 1000 Hz and commands up to 2 period(s) late:
#   ppc-tune --params config/paper_t1_1khz.yaml --delay 2 --out ppc_sim_pkg/config/paper_t1_1khz_delay2.yaml --trials 16 --seed 0 --error-weight 10 --range Kp=431.1 --range Kv=58.13 --range KI=18.89 --range k_eps=0.005703 --range rho_inf=0.0015:0.0027 --range l=4.929 --range rho_0=0.2832 --workers 1
# Search: Optuna 5.0.0 TPE (constrained, multivariate), seed 0, 16 trials in batches of 4 (6 feasible), 20 s on 1 worker(s); selected trial 13.
#   ranges (first component; the others keep the input's ratios; log scale): Kp 431.1, Kv 58.13, KI 18.89, k_eps 0.005703, rho_inf 0.0015..0.0027, l 4.929, rho_0 0.2832
#   objective: settling time + 10 s x log10(final |e| / tolerance) at the worst delay; tolerance 0.02, 0.02, 0.02
#   constraints at delays 0, 1, 2: the linearised verdict feasible, the funnel held in the simulated scenario (disturbance included), effort and velocity within the URDF's limits, torque rate not judged
#   changed from the input: Kp 170 -> 431.1, Kv 60 -> 58.13, KI 10 -> 18.89, k_eps 0.05 -> 0.005703, rho_inf 0.01 -> 0.002433, l 2 -> 4.929, rho_0 0.2 -> 0.2832
# Achieved (ppc-check --params THIS_FILE --delay 2 --settle-tol 0.02: PASS), settled: every |e_i| below 0.02, 0.02, 0.02 for good (the objective's tolerance):
#   delay 0: linearised feasible x2.74; funnel held, smallest margin 8.9% rho (z); settled 0.206 s; final |e| 0.00114 m; peak torque x0.319 effort, rate 3.187e+04 N m/s (first 3.187e+04), speed x0.0249 limit
#   delay 1: linearised feasible x1.45; funnel held, smallest margin 8.9% rho (z); settled 0.206 s; final |e| 0.00114 m; peak torque x0.319 effort, rate 3.187e+04 N m/s (first 3.187e+04), speed x0.025 limit
#   delay 2: linearised feasible x1.01; funnel held, smallest margin 8.89% rho (z); settled 0.205 s; final |e| 0.00114 m; peak torque x0.319 effort, rate 3.187e+04 N m/s (first 3.187e+04), speed x0.0257 limit
# Against the input at the same tolerance (ppc-check --params config/paper_t1_1khz.yaml --delay 2 --settle-tol 0.02: PASS), worst delay: settled 0.667 s -> 0.206 s, the tuned set settles faster than the input, by 0.461 s; final |e| 0.00478 m -> 0.00114 m; objective J -5.551 s -> -12.24 s.
# One file configures both nodes; give the same file to both (--params-file).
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
    Kp: [431.1, 431.1, 431.1]
    Kv: [58.13, 58.13, 58.13]
    KI: [18.89, 18.89, 18.89]
    k_eps: 0.005703
    rho_0: 0.2832
    rho_inf: 0.002433
    l: 4.929
    base_frame: base_link
ppc_scenario:
  ros__parameters:
    goal_position: [0.2, 0.25, 0.2]      # X_d [m] in base_link
    duration: 10.0                       # [s] of simulated time
