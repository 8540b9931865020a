# mls system configuration: geometry and noise shared by every node and tool (schema: mls/config.py,
# facts: docs/interfaces.md). Key names carry their unit as a suffix. Values: the backpack of the
# default simulated walk (config/scenarios/default.yaml), which follows Heinz et al. (MCG 2016).
map:
  origin: null            # {lat_deg, lon_deg, h_m}; null = from the bag, else the first RTK fix
gnss:
  antenna_lever_arm_m: [-0.10, 0.45, 0.40]   # primary antenna reference point in base_link (FLU)
  baseline_body_m: [0.0, -0.90, 0.0]         # primary -> secondary antenna, base_link
  datum: WGS84
  leap_seconds: 18
magnetometer:
  declination_deg: 2.0
  hard_iron_t: [0.0, 0.0, 0.0]
hokuyo:
  scs_phase_s: 0.003125   # SCS edge -> step 0 (not in the data sheet; measured per unit)
imu:
  gyro_arw_deg_rth: 0.3
  accel_vrw_m_s_rth: 0.03
  gyro_bias_instability_deg_h: 5.0
  accel_bias_instability_mg: 0.1
  latency_s: 0.0
calibration: calibration.yaml
