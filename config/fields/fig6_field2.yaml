# Figure 6, field 2: P1 and P7 tilted and moved off the scanner height, so they see pitch rotations too
# The paper's Figure 6/7 experiment: 7 planes, 4 stations in a corridor (profile across it), the
# laser mounted with boresight (90, 0, 90) deg so that its x axis (alpha's rotation axis) is the
# base_link y axis, the pitch axis. The exemplary system of Section 3.3 as a-priori sigma:
# [sxyz sphitheta spsi sd sa] = [0.01 m 0.05 deg 0.1 deg 0.002 m 0.02 deg]; TLS at the level of the laser.
# Compare: mls calibrate simulate config/fields/fig6_field1.yaml --compare config/fields/fig6_field2.yaml
field:
  name: fig6_field2
  description: 'Figure 6, field 2: P1 and P7 tilted and moved off the scanner height,
    so they see pitch rotations too'
  planes:
  - name: P1
    centre_m: [0.1, 3.0, 0.4]
    normal: [0.55, -0.8, 0.2]
    width_m: 0.6
    height_m: 0.9
  - name: P2
    centre_m: [0, 2.2, 3.6]
    normal: [0.3, -0.5, -0.8]
    width_m: 0.6
    height_m: 0.9
  - name: P3
    centre_m: [0, 0.0, 4.2]
    normal: [0, 0.3, -1]
    width_m: 0.6
    height_m: 0.9
  - name: P4
    centre_m: [0, -2.6, 3.9]
    normal: [0, 0.6, -0.8]
    width_m: 0.6
    height_m: 0.9
  - name: P5
    centre_m: [0, 1.6, 0.0]
    normal: [0, -0.3, 0.95]
    width_m: 0.6
    height_m: 0.9
  - name: P6
    centre_m: [0, -1.6, -0.3]
    normal: [0.3, 0.3, 0.9]
    width_m: 0.6
    height_m: 0.9
  - name: P7
    centre_m: [0, 3.8, 2.7]
    normal: [-0.6, -0.8, -0.1]
    width_m: 0.6
    height_m: 0.9
  stations:
  - name: ST1
    position_m: [-0.08, 0.0, 1.3]
    rpy_deg: [2.0, -1.5, -1.5]
  - name: ST2
    position_m: [-0.03, 0.3, 1.3]
    rpy_deg: [-2.5, 1.0, 1.0]
  - name: ST3
    position_m: [0.03, -0.2, 1.3]
    rpy_deg: [1.0, 2.0, 1.5]
  - name: ST4
    position_m: [0.08, 0.1, 1.3]
    rpy_deg: [-1.5, -2.0, -1.0]
  mounting:
    lever_arm_m: [0.1, 0.0, 0.25]
    boresight_deg: [90.0, 0.0, 90.0]
  sigma: {laser_d_m: 0.002, laser_a_deg: 0.02, tls_se_m: 0.002, tls_ze_deg: 0.02,
    tls_re_deg: 0.02, pose_xyz_m: 0.01, pose_rp_deg: 0.05, pose_yaw_deg: 0.1}
  tls:
    position_m: [4.0, 0.0, 1.6]
    yaw_deg: 180.0
    spacing_m: 0.05
    margin_m: 0.02
