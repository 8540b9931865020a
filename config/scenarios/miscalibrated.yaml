# The default walk, but the system believes a calibration off the truth (what a calibration must
# find): lever arm 2 cm off in x, boresight 0.5 deg off in gamma and 0.3 deg in alpha.
extends: default.yaml
name: miscalibrated
calibration:
  believed_lever_arm_m: [0.2763, -0.0957, -0.0653]
  believed_boresight_deg: [89.83, -0.63, 119.99]
