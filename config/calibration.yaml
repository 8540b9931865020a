# Extrinsic calibration of the laser (s-frame) in base_link (the contract's "Calibration YAML").
# Values from Heinz et al. 2016, Table 1 (boresight rounded to 0.01 deg as in the contract), 1-sigma
# from the same table; the simulator's
# default truth uses the same values. R_s^b = Rz(gamma) Ry(beta) Rx(alpha), angles in degrees.
mls_calibration:
  version: 1
  lever_arm_m:   {x: 0.2563, y: -0.0957, z: -0.0653}
  boresight_deg: {alpha: 89.53, beta: -0.63, gamma: 119.49}
  sigma:         {x_m: 0.0043, y_m: 0.0039, z_m: 0.0041, alpha_deg: 0.0892, beta_deg: 0.0545, gamma_deg: 0.1132}
  correlation:   null        # or a 6x6 list in the order x, y, z, alpha, beta, gamma
