# A calibration survey in the paper-like calibration field (config/fields/paper.yaml, Heinz et al.
# 2016, Section 3.2): 8 planar targets of 0.6 m x 0.9 m at 2.5-7.5 m, two walls of 4 stacked targets
# with distinct orientations, and 10 static stations of the backpack within 0.7 m of the field centre
# at different roll/pitch/yaw (the operator stands still, tilts and turns the backpack between
# stations). The scene holds only the ground and the targets. The base_link poses and the mounting
# are the field's, so the bag and `mls calibrate simulate config/fields/paper.yaml` describe the same
# network. The first station is longer (the fusion's static alignment).
# Run:  mls simulate config/scenarios/calibration_survey.yaml -o /tmp/cal_bag
#       mls calibrate simulate-tls /tmp/cal_bag -o /tmp/cal_tls
#       mls calibrate run /tmp/cal_bag --planes /tmp/cal_tls/planes.yaml -o /tmp/cal_out
# (docs/calibration.md)
extends: default.yaml
name: calibration-survey
duration_s: null

scene:
  ground: {z_m: 0.0, x_min_m: -10.0, x_max_m: 10.0, y_min_m: -10.0, y_max_m: 10.0, reflectivity: 0.25}
  buildings: []
  walls: []
  poles: []
  targets:          # = the field's planes (width along z x n, height along n x width)
    - {name: P1, centre_m: [2.252, 1.3, 0.5], normal: [-0.7631, 0.0668, 0.6428]}
    - {name: P2, centre_m: [3.187, 2.07, 1.3], normal: [-0.3407, -0.9361, 0.0872]}
    - {name: P3, centre_m: [4.677, 2.7, 2.4], normal: [-0.8925, 0.1574, -0.4226]}
    - {name: P4, centre_m: [6.038, 3.921, 3.9], normal: [-0.3536, -0.6124, -0.7071]}
    - {name: P5, centre_m: [-2.252, -1.3, 0.5], normal: [0.3237, 0.6943, 0.6428]}
    - {name: P6, centre_m: [-3.187, -2.07, 1.3], normal: [0.9811, -0.173, 0.0872]}
    - {name: P7, centre_m: [-4.677, -2.7, 2.4], normal: [0.31, 0.8517, -0.4226]}
    - {name: P8, centre_m: [-6.038, -3.921, 3.9], normal: [0.7071, -0.0, -0.7071]}

walk:
  stations:         # base_link pose while standing (map ENU m; roll, pitch, yaw deg)
    - {name: ST1, position_m: [0.7, 0.0, 1.3], rpy_deg: [0.8, -3.1, 90.0], dwell_s: 12.0, move_s: 3.0}
    - {name: ST2, position_m: [0.566, 0.411, 1.3], rpy_deg: [-2.6, -2.5, 273.5], dwell_s: 8.0, move_s: 3.0}
    - {name: ST3, position_m: [0.216, 0.666, 1.3], rpy_deg: [9.7, 2.7, 269.5], dwell_s: 8.0, move_s: 3.0}
    - {name: ST4, position_m: [-0.216, 0.666, 1.3], rpy_deg: [3.5, -3.4, 266.0], dwell_s: 8.0, move_s: 3.0}
    - {name: ST5, position_m: [-0.566, 0.411, 1.3], rpy_deg: [3.6, -7.5, 266.0], dwell_s: 8.0, move_s: 3.0}
    - {name: ST6, position_m: [-0.7, 0.0, 1.3], rpy_deg: [-9.0, 7.0, 101.5], dwell_s: 8.0, move_s: 3.0}
    - {name: ST7, position_m: [-0.566, -0.411, 1.3], rpy_deg: [-9.8, 9.6, 97.0], dwell_s: 8.0, move_s: 3.0}
    - {name: ST8, position_m: [-0.216, -0.666, 1.3], rpy_deg: [6.5, 5.7, 279.0], dwell_s: 8.0, move_s: 3.0}
    - {name: ST9, position_m: [0.216, -0.666, 1.3], rpy_deg: [-9.0, -5.9, 87.0], dwell_s: 8.0, move_s: 3.0}
    - {name: ST10, position_m: [0.566, -0.411, 1.3], rpy_deg: [7.0, -1.4, 87.0], dwell_s: 8.0, move_s: 3.0}

calibration:        # the TRUE mounting is the default scenario's (= the field's to 0.004 deg); the
                    # system believes an approximate one (the initial values of the calibration,
                    # written as the bag's mls.calibration): 1.5 cm, 0.2-0.3 deg off
  believed_lever_arm_m: [0.2713, -0.0857, -0.0653]
  believed_boresight_deg: [89.73, -0.63, 119.79]

output:
  truth_points: false
