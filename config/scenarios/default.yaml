# The default scenario of `mls simulate` (schema: mls_sim/scenario.py; every key carries its unit).
# A walk along a street of box buildings in the map frame (ENU metres at map_origin):
# 20 s standing still at the start (for alignment), ~1.2 m/s east with a lane change, a stop, a
# turn on the spot, and back west. White RTK noise, no float period, no outage.
name: default-street-walk
start_utc: '2026-06-01T10:00:00Z'   # UTC start epoch (stamps are GPS-derived UTC)
duration_s: null                    # null = the whole walk (~113 s); --duration crops
seed: 1
leap_seconds: 18
map_origin: {lat_deg: 47.3769, lon_deg: 8.5417, h_m: 408.0}

scene:
  ground: {z_m: 0.0, x_min_m: -40.0, x_max_m: 110.0, y_min_m: -40.0, y_max_m: 40.0, reflectivity: 0.25}
  buildings:
    # north side of the street (facade at y = 5 m), pitched roofs with the ridge along the street:
    # the end walls facing the alleys are gables (pentagons, normals along the path)
    - {name: n1, x_min_m: -15.0, x_max_m: 8.0, y_min_m: 5.0, y_max_m: 15.0, eaves_height_m: 9.0, ridge_height_m: 13.0, ridge_axis: x}
    - {name: n2, x_min_m: 11.0, x_max_m: 24.0, y_min_m: 5.0, y_max_m: 14.0, eaves_height_m: 10.0, ridge_height_m: 14.0, ridge_axis: x}
    - {name: n3, x_min_m: 27.5, x_max_m: 40.0, y_min_m: 5.0, y_max_m: 15.0, eaves_height_m: 8.0, ridge_height_m: 12.0, ridge_axis: x}
    - {name: n4, x_min_m: 43.0, x_max_m: 62.0, y_min_m: 5.0, y_max_m: 16.0, eaves_height_m: 11.0}
    # south side (facade at y = -5.5 m)
    - {name: s1, x_min_m: -15.0, x_max_m: 5.0, y_min_m: -16.0, y_max_m: -5.5, eaves_height_m: 12.0}
    - {name: s2, x_min_m: 8.0, x_max_m: 22.0, y_min_m: -15.0, y_max_m: -5.5, eaves_height_m: 10.0, ridge_height_m: 13.5, ridge_axis: x}
    - {name: s3, x_min_m: 25.0, x_max_m: 38.0, y_min_m: -14.0, y_max_m: -5.5, eaves_height_m: 13.0}
    - {name: s4, x_min_m: 41.0, x_max_m: 62.0, y_min_m: -16.0, y_max_m: -5.5, eaves_height_m: 9.0, ridge_height_m: 12.0, ridge_axis: x}
    # closing the street in the east, across the path
    - {name: e1, x_min_m: 66.0, x_max_m: 76.0, y_min_m: -16.0, y_max_m: 16.0, eaves_height_m: 10.0, ridge_height_m: 14.0, ridge_axis: y}
  walls:
    # garden walls with a gable top in the south alleys, across the path
    - {name: gw1, from_m: [6.5, -5.5], to_m: [6.5, -12.0], height_m: 2.5, ridge_height_m: 3.5}
    - {name: gw2, from_m: [39.5, -5.5], to_m: [39.5, -12.0], height_m: 2.2, ridge_height_m: 3.0}
  poles:   # street lights and sign posts on both sidewalks
    - {x_m: 4.0, y_m: -3.8, radius_m: 0.08, height_m: 5.0}
    - {x_m: 14.0, y_m: -3.8, radius_m: 0.08, height_m: 5.0}
    - {x_m: 24.0, y_m: -3.8, radius_m: 0.08, height_m: 5.0}
    - {x_m: 34.0, y_m: -3.8, radius_m: 0.08, height_m: 5.0}
    - {x_m: 44.0, y_m: -3.8, radius_m: 0.08, height_m: 5.0}
    - {x_m: 9.0, y_m: 3.6, radius_m: 0.05, height_m: 2.6}
    - {x_m: 19.0, y_m: 3.6, radius_m: 0.05, height_m: 2.6}
    - {x_m: 29.0, y_m: 3.6, radius_m: 0.05, height_m: 2.6}
    - {x_m: 39.0, y_m: 3.6, radius_m: 0.05, height_m: 2.6}
  targets:
    # calibration field (0.6 m x 0.9 m planar targets, as in the paper) around the start, 3 cm in
    # front of the facades, some rotated in-plane and some tilted so that all six parameters show
    # Seen horizontally on the scanner's left only: the north side while walking east (profile
    # about 2.9 m behind the walker), the south side while walking back west.
    - {name: T01, centre_m: [-1.0, 4.97, 1.2], normal: [0, -1, 0]}
    - {name: T02, centre_m: [1.5, 4.97, 2.6], normal: [0, -1, 0], rotation_deg: 30}
    - {name: T03, centre_m: [3.5, 4.97, 0.8], normal: [0, -1, 0], rotation_deg: -20}
    - {name: T04, centre_m: [5.5, 4.97, 3.4], normal: [0, -1, 0], rotation_deg: 90}
    - {name: T05, centre_m: [7.5, 4.97, 1.8], normal: [0, -1, 0], rotation_deg: 45}
    - {name: T06, centre_m: [2.0, 4.6, 4.5], normal: [0.3, -0.8, -0.5]}
    - {name: T07, centre_m: [6.0, 4.6, 5.5], normal: [-0.3, -0.8, -0.5], rotation_deg: 15}
    - {name: T08, centre_m: [-1.0, -5.47, 1.5], normal: [0, 1, 0]}
    - {name: T09, centre_m: [1.5, -5.47, 3.0], normal: [0, 1, 0], rotation_deg: 60}
    - {name: T10, centre_m: [3.0, -5.47, 6.0], normal: [0, 1, 0], rotation_deg: -35}
    - {name: T11, centre_m: [5.5, -5.2, 8.0], normal: [0.2, 0.8, -0.55]}
    - {name: T12, centre_m: [1.5, 2.5, 0.01], normal: [0, 0, 1], rotation_deg: 20}

walk:
  start_m: [0.0, 0.0]
  start_yaw_deg: 0.0        # x of base_link pointing East, along the street
  height_m: 1.35            # base_link (IMU) above the ground
  roll_deg: 1.5             # static tilt of the backpack (within a few degrees of level)
  pitch_deg: -2.0
  speed_mps: 1.2
  ramp_s: 1.5               # smooth speed ramps at starts and stops
  legs:
    - {kind: stand, duration_s: 20.0}       # standing still for the alignment
    - {kind: straight, length_m: 12.0}
    - {kind: arc, length_m: 6.0, turn_deg: 12.0}    # lane change to the left ...
    - {kind: arc, length_m: 6.0, turn_deg: -12.0}   # ... and straight again
    - {kind: straight, length_m: 18.0}
    - {kind: stand, duration_s: 4.0}        # a stop
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}  # turning on the spot
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 20.0}      # and back west
    - {kind: arc, length_m: 6.0, turn_deg: 10.0}
    - {kind: arc, length_m: 6.0, turn_deg: -10.0}
    - {kind: straight, length_m: 16.0}     # past the start, so the south targets are swept
    - {kind: stand, duration_s: 5.0}
  gait:
    step_hz: 1.9            # steps per second; sway, roll and yaw wobble at the stride rate (half)
    bob_m: 0.03             # vertical step bobbing
    sway_m: 0.02            # lateral sway
    surge_m: 0.01
    roll_deg: 2.5
    pitch_deg: 1.5
    yaw_deg: 2.0
    lean_deg: 3.0           # forward lean while walking
    harmonics:              # the gait vibration (multiples of the stride frequency)
      - {multiple: 4, z_m: 0.004, pitch_deg: 0.3}
      - {multiple: 6, z_m: 0.0015, roll_deg: 0.15, yaw_deg: 0.1}
      - {multiple: 8, z_m: 0.0006, lateral_m: 0.0005, pitch_deg: 0.08}

calibration:                # the TRUE calibration (the paper's values in the contract's frames)
  lever_arm_m: [0.2563, -0.0957, -0.0653]
  boresight_deg: [89.53, -0.63, 119.49]   # alpha, beta, gamma: R_s^b = Rz(gamma) Ry(beta) Rx(alpha)
  believed_lever_arm_m: null              # what the system YAML believes; null = the truth
  believed_boresight_deg: null
  sigma: {x_m: 0.0043, y_m: 0.0039, z_m: 0.0041, alpha_deg: 0.089, beta_deg: 0.055, gamma_deg: 0.113}

hokuyo:                     # UTM-30LX-EW
  period_s: 0.025           # 40 Hz
  drift_ppm: 0.0
  scs_phase_s: 0.003125     # SCS edge -> step 0 (the system YAML carries the same value)
  first_scs_s: 0.0113
  range_noise_m: 0.005      # sigma below the knee ...
  range_noise_knee_m: 10.0
  range_noise_slope_mm_per_m: 0.5   # ... + 0.5 mm per m beyond it
  max_range_m: 30.0
  max_incidence_deg: 85.0
  latency_s: 0.004

imu:                        # ADIS16488-class, synced by the bridge at 200 Hz
  rate_hz: 200.0
  gyro_arw_deg_rth: 0.3
  accel_vrw_m_s_rth: 0.03
  gyro_bias_instability_deg_h: 5.0
  accel_bias_instability_mg: 0.1
  gyro_bias_turn_on_deg_h: 5.0
  accel_bias_turn_on_mg: 1.0
  bias_correlation_time_s: 300.0

magnetometer:               # HMC5883L-class on a side arm
  rate_hz: 50.0
  field_ut: 48.0
  inclination_deg: 63.5
  declination_deg: 2.5
  noise_ut: 0.2
  hard_iron_ut: [3.0, -1.5, 2.0]
  position_m: [0.0, 0.30, 0.10]   # closer to the IMU = a larger disturbance (1/r^3)
  dipole_am2: [0.05, 0.02, 0.08]
  dipole_variation_pct: 20.0

gnss:                       # RTK receiver and GNSS compass
  rate_hz: 10.0
  antenna_lever_arm_m: [-0.10, 0.05, 0.55]
  baseline_body_m: [0.0, -0.9, 0.0]   # primary -> secondary antenna (lateral: yaw and roll)
  sigma_h_m: 0.01
  sigma_v_m: 0.02
  gm_sigma_h_m: 0.0         # time-correlated part (off by default)
  gm_sigma_v_m: 0.0
  gm_time_s: 60.0
  latency_min_s: 0.03
  latency_max_s: 0.08
  float_periods: []         # e.g. [{start_s: 60, end_s: 70, sigma_h_m: 0.15, sigma_v_m: 0.3}]
  outages: []               # e.g. [{start_s: 80, end_s: 85}]
  compass_sigma_m: 0.003

timing:
  bridge_drift_ppm: 20.0
  bridge_latency_s: 0.0015
  bridge_jitter_s: 0.0003
  transport_latency_s: 0.0012

output:
  truth_points: true
  truth_rate_hz: 200.0
