# Controller node parameters. Defaults are the paper's values (section 4.1, 4.2); the ones the
# paper does not give are marked and chosen in docs/errata.md.
# test/test_params.py reads this file; furuta_ros/core/controllers PARAMETER_SPECS validates it.
controller:
  ros__parameters:
    controller_type: dual_ann   # dual_ann | sign | shl | moreno | sicard | lqr
    mode: balance               # balance (the paper) | swingup (from hanging, then the catch)
    rate_hz: 1000.0
    max_torque_nm: 50.0         # output saturation; above every peak of the paper's runs (the paper has none)
    dual_ann:                   # eq. (34); also used by sign (48) and shl (no U_cor)
      hidden_neurons: 7
      lambda: 10.0
      kv: 1.0
      f_w: 100.0
      f_v: 50.0
      k: 1.0
      f_b: 5.0
      f_alpha: 2.0
      k_alpha: 1.0
      delta: 2.0
      p: 0.02                   # not in the paper: p / eps = delta, eps = 0.01 rad
      eps: 0.01                 # not in the paper
      e1_delay_s: 0.01          # not in the paper: 10 samples at 1 kHz
      accel_filter_tau_s: 0.005 # not in the paper: causal arm-acceleration estimate
      sign_gain: 1.0            # U2 of (48): sign(r) with unit gain
      sign_convention: corrected  # corrected (ERRATA 4) | printed (falls)
      arm_lambda: 0.0           # not in the paper: > 0 regulates the arm (0 < it < lambda)
      arm_setpoint: 0.0         # the arm's set-point, rad, with arm_lambda > 0
      arm_rate_weight: 1.0      # not in the paper: rho, weight of de0 in r (< c/d for stability)
      torque_scale: 1.0         # not in the paper: multiplies the law's torque (docs/model.md, QUBE-Servo 2)
      init: zero                # zero (as printed) | random
      init_seed: 0
      init_scale: 0.1
    moreno:                     # eqs. (41)-(42), Moreno-Valenzuela et al. 2016
      hidden_neurons: 10
      kp: 1.05
      delta: 0.035
      delta1: 3.0
      delta2: 8.0
      alpha: 1.0
      n_gain: 1.05
      r_gain: 8.53
      arm_rate_weight: 1.0      # not in the paper: rho on the arm terms of y
      torque_scale: 1.0         # not in the paper
      init: zero
      init_seed: 0
      init_scale: 0.1
    sicard:                     # eqs. (43)-(44), Chaoui and Sicard
      hidden_neurons: 6
      lambda: 0.5
      psi1: 20.0
      psi2: 30.0
      kd: 1.757
      learning_rate: 1.0        # not in the paper
      torque_scale: 1.0         # not in the paper
      init: zero
      init_seed: 0
      init_scale: 0.1
    lqr:                        # reference: LQR on the upright linearisation (Bryson's rule)
      q_diag: [4.0, 400.0, 1.0, 0.25]
      r_weight: 0.25
    swingup:                    # mode swingup: energy swing-up (docs/model.md, "Swing-up from hanging")
      k_energy: 50.0            # not in the paper (nor is the swing-up): Astrom-Furuta's k
      max_arm_acceleration: 50.0
      energy_margin: 0.05       # energy target 5 % of the swing above upright
      arm_kp: 0.0
      arm_kd: 0.0
      arm_rate_servo: 0.0       # 0: the arm is a torque source (the simulator); a motor: Kc Ke r^2 / R
      catch_deg: 20.0
      catch_energy: 0.1
      release_deg: 45.0
