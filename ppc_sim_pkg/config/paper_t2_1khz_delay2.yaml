# Tuned by ppc-tune from config/paper_t2_1khz.yaml on 2026-12-24 08:10 UTC, for 1000 Hz and commands up to 2 period(s) late:
#   ppc-tune --params config/paper_t2_1khz.yaml --delay 2 --out ppc_sim_pkg/config/paper_t2_1khz_delay2.yaml --trials 80 --seed 0 --allow-gravity-feedforward --max-final-error 1e-5 --min-margin 0.04
# Search: Optuna 5.0.0 TPE (constrained, multivariate), seed 0, 80 trials in batches of 4 (23 feasible), 363 s on 2 worker(s); selected trial 77.
#   ranges (first component; the others keep the input's ratios; log scale): Kp 18.75..300, Kv 25..400, KI 0.75..75, k_eps 0.0005..0.05, beta 0.01..1, rho_inf 0.0025..0.04, l 0.5..8, rho_0 0.1..0.4, gravity_feedforward false/true
#   objective: settling time + 1 s x log10(final |e| / tolerance) at the worst delay; tolerance 0.02, 0.02, 0.02
#   constraints at delays 0, 1, 2: the linearised verdict feasible, the funnel held in the simulated scenario (disturbance included), effort and velocity within the URDF's limits, torque rate not judged, final |e| <= 1e-05 m, every error at least 4% of rho inside its bound
#   changed from the input: Kp 75 -> 103.2, Kv 100 -> 89.7, KI 7.5 -> 1.188, k_eps 0.005 -> 0.006772, beta 0.1 -> 0.1017, rho_inf 0.01 -> 0.00853, l 2 -> 1.975, rho_0 0.2 -> 0.1213, gravity_feedforward false -> true
# Achieved (ppc-check --params THIS_FILE --delay 2 --settle-tol 0.02: PASS), settled: every |e_i| below 0.02, 0.02, 0.02 for good (the objective's tolerance):
#   delay 0: linearised feasible x3.99; funnel held, smallest margin 6.33% rho (x); settled 0.831 s; final |e| 1.14e-06 m; peak torque x0.0632 effort, rate 6325 N m/s (first 6325), speed x0.00516 limit
#   delay 1: linearised feasible x1.97; funnel held, smallest margin 6.33% rho (x); settled 0.831 s; final |e| 1.14e-06 m; peak torque x0.0643 effort, rate 6325 N m/s (first 6325), speed x0.00517 limit
#   delay 2: linearised feasible x1.17; funnel held, smallest margin 6.33% rho (x); settled 0.831 s; final |e| 1.14e-06 m; peak torque x0.0788 effort, rate 6325 N m/s (first 6325), speed x0.00517 limit
# Against the input at the same tolerance (ppc-check --params config/paper_t2_1khz.yaml --delay 2 --settle-tol 0.02: PASS), worst delay: settled 1.141 s -> 0.831 s, the tuned set settles faster than the input, by 0.310 s; final |e| 0.000329 m -> 1.14e-06 m; objective J -0.6428 s -> -3.413 s.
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
    transformation: T2
    M: 0.1
    beta: 0.1017
    Kp: [103.2, 103.2, 103.2]
    Kv: [89.7, 89.7, 89.7]
    KI: [1.188, 1.188, 1.188]
    k_eps: 0.006772
    rho_0: 0.1213
    rho_inf: 0.00853
    l: 1.975
    base_frame: base_link
    gravity_feedforward: true
ppc_scenario:
  ros__parameters:
    goal_position: [0.2, 0.25, 0.2]      # X_d [m] in base_link
    duration: 10.0                       # [s] of simulated time
