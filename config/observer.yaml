# /**/observer: this node in any namespace (rcl matches a bare 'observer:' to /observer only)
/**/observer:
  ros__parameters:
    observer:
      method: hgo                     # hgo | kalman | ekf (docs/estimators.md); start only
      # hgo: the paper's high-gain observer (eqs. 24-35)
      a: 2000.0                       # rad/s, all error poles at -G a (eq. 35)
      G: 1.0
      form: corrected                 # corrected | literal (eq. 26 as printed: unstable)
      speed_bound_rad_s: 5.0          # M_s (eq. 34)
      deflection_bound_rad: 0.05      # N_s
      force_bound_n: 1000.0           # F_m: the literal form's F_s bound; does not limit the estimate
      jacobian_bound_m: 1.0           # bound on ||J^T||
      substeps: 1                     # RK4 steps per period (hgo and the Kalman filters)
      # kalman, ekf: Kalman filters on the flexible-joint model, position-only by default
      kalman_force_psd_n2_s: 1.0             # S_F: force random walk, N^2/s
      kalman_force_rate_psd_n2_s3: 1.0e+5    # S_R: force-rate random walk, N^2/s^3 (0: none)
      kalman_torque_psd_n2m2_s: 1.0e-4       # S_m: motor torque noise, link side, N^2 m^2 s
      kalman_position_noise_counts: 0.28867513459481287   # RMS counts: 1/sqrt(12), the quantum
      kalman_counts_per_rev: 4096
      kalman_speed_noise_rad_s: 0.0          # RMS of a measured motor speed; 0: not used
      kalman_min_decay_1_s: 0.0              # every error mode decays at least this fast, 1/s; 0: plain DARE
    # A robot.* value here overrides robot.yaml for the model the observer assumes.
