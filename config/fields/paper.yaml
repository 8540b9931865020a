# The paper-like calibration field (Heinz et al. 2016, Section 3.2): 8 planes of 0.6 m x 0.9 m at
# 2.5-7.5 m from 10 static stations of the backpack, two walls of 4 stacked planes with distinct
# orientations (each station sees 4 planes at once), the paper's mounting (Table 1) and its VCE
# results (Table 1) as the sigma of the averaged observations, with sigma_psi = 2 sigma_phi,theta
# (tie_yaw). ENU of the field, metres; angles in degrees.
# Run: mls calibrate simulate config/fields/paper.yaml --monte-carlo 400
field:
  name: paper
  planes:
  - name: P1
    centre_m: [2.252, 1.3, 0.5]
    normal: [-0.7631, 0.0668, 0.6428]
    width_m: 0.6
    height_m: 0.9
  - name: P2
    centre_m: [3.187, 2.07, 1.3]
    normal: [-0.3407, -0.9361, 0.0872]
    width_m: 0.6
    height_m: 0.9
  - name: P3
    centre_m: [4.677, 2.7, 2.4]
    normal: [-0.8925, 0.1574, -0.4226]
    width_m: 0.6
    height_m: 0.9
  - name: P4
    centre_m: [6.038, 3.921, 3.9]
    normal: [-0.3536, -0.6124, -0.7071]
    width_m: 0.6
    height_m: 0.9
  - name: P5
    centre_m: [-2.252, -1.3, 0.5]
    normal: [0.3237, 0.6943, 0.6428]
    width_m: 0.6
    height_m: 0.9
  - name: P6
    centre_m: [-3.187, -2.07, 1.3]
    normal: [0.9811, -0.173, 0.0872]
    width_m: 0.6
    height_m: 0.9
  - name: P7
    centre_m: [-4.677, -2.7, 2.4]
    normal: [0.31, 0.8517, -0.4226]
    width_m: 0.6
    height_m: 0.9
  - name: P8
    centre_m: [-6.038, -3.921, 3.9]
    normal: [0.7071, -0.0, -0.7071]
    width_m: 0.6
    height_m: 0.9
  stations:
  - name: ST1
    position_m: [0.7, 0.0, 1.3]
    rpy_deg: [0.8, -3.1, 90.0]
  - name: ST2
    position_m: [0.566, 0.411, 1.3]
    rpy_deg: [-2.6, -2.5, 273.5]
  - name: ST3
    position_m: [0.216, 0.666, 1.3]
    rpy_deg: [9.7, 2.7, 269.5]
  - name: ST4
    position_m: [-0.216, 0.666, 1.3]
    rpy_deg: [3.5, -3.4, 266.0]
  - name: ST5
    position_m: [-0.566, 0.411, 1.3]
    rpy_deg: [3.6, -7.5, 266.0]
  - name: ST6
    position_m: [-0.7, 0.0, 1.3]
    rpy_deg: [-9.0, 7.0, 101.5]
  - name: ST7
    position_m: [-0.566, -0.411, 1.3]
    rpy_deg: [-9.8, 9.6, 97.0]
  - name: ST8
    position_m: [-0.216, -0.666, 1.3]
    rpy_deg: [6.5, 5.7, 279.0]
  - name: ST9
    position_m: [0.216, -0.666, 1.3]
    rpy_deg: [-9.0, -5.9, 87.0]
  - name: ST10
    position_m: [0.566, -0.411, 1.3]
    rpy_deg: [7.0, -1.4, 87.0]
  mounting:
    lever_arm_m: [0.2563, -0.0957, -0.0653]
    boresight_deg: [89.5296, -0.6338, 119.4931]
  sigma: {laser_d_m: 0.0008, laser_a_deg: 0.1073, tls_se_m: 0.0011, tls_ze_deg: 0.0032,
    tls_re_deg: 0.0051, pose_xyz_m: 0.0105, pose_rp_deg: 0.1595, pose_yaw_deg: 0.319}
  tie_yaw: true
  tls:
    position_m: [0.0, 0.0, 1.6]
    yaw_deg: 0.0
    spacing_m: 0.05
    margin_m: 0.02
