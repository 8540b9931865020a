# ROS 2 parameters of the mls nodes: one section per node (node name = section name).
#   python -m mls_driver.bridge.node --ros-args --params-file config/nodes.yaml
# Every node also takes `system_config` (the system YAML; empty = config/system.yaml), which
# holds the rig facts (mounting, lever arms, scs_phase_s, leap seconds); these files only say how
# to reach the devices and what to publish. Units: seconds [s], radians [rad], bit/s. Floats must
# be written with a decimal point (rcl refuses 1 for a float; the nodes say so naming the key).
# Reference of every parameter: docs/drivers.md.

# --- PPS/SCS trigger bridge: /imu/data_raw /imu/mag /time/pps /time/scs
bridge:
  ros__parameters:
    system_config: ""                   # system YAML (empty: config/system.yaml)
    port: "/dev/ttyACM0"                # serial port of the bridge (a tty, a pty, or a pyserial URL)
    baud: 921600                        # baud rate [bit/s] (ignored by ptys and USB CDC)
    frame_id: "base_link"               # frame_id of /imu/data_raw and /imu/mag
    transport_latency_s: 0.0005         # bridge -> host latency [s] (header.stamp of /time/pps, /time/scs)
    read_timeout_s: 0.05                # blocking read timeout of the serial port [s]
    backoff_initial_s: 0.25             # first reopen delay [s] (doubles per failure)
    backoff_max_s: 5.0                  # longest reopen delay [s]
    poll_period_s: 0.005                # publish timer period [s]

# --- Hokuyo UTM-30LX-EW (SCIP 2.0 over TCP): /scan
hokuyo:
  ros__parameters:
    system_config: ""                   # system YAML (empty: config/system.yaml)
    ip_address: "192.168.0.10"          # sensor IP address (the UTM-30LX-EW default)
    ip_port: 10940                      # sensor TCP port
    frame_id: "laser"                   # frame_id of /scan
    angle_min: -2.356194490192345       # first angle to publish [rad] (sensor frame, 0 = front, CCW +)
    angle_max: 2.356194490192345        # last angle to publish [rad]
    cluster: 1                          # steps merged into one range (1..99)
    skip: 0                             # rotations skipped between scans (0..9)
    publish_intensity: false            # stream ME (ranges + intensities) instead of MD
    time_offset: 0.0                    # added to every stamp [s]
    reliable_subscriptions: false       # subscribe /time/scs reliable (default best-effort)
    connect_timeout_s: 2.0              # TCP connect timeout [s]
    read_timeout_s: 1.0                 # link declared lost after this long without data [s]
    backoff_initial_s: 0.25             # first reconnect delay [s] (doubles per failure)
    backoff_max_s: 5.0                  # longest reconnect delay [s]
    poll_period_s: 0.01                 # publish timer period [s]
    scs_wait_s: 0.1                     # longest wait of a scan for its /time/scs edge [s]
    scs_timeout_s: 1.0                  # no /time/scs this long -> host clock stamps [s]

# --- GNSS receiver (NMEA / NovAtel / UBX): /gnss/fix /gnss/baseline /gnss/heading /gnss/raw
gnss:
  ros__parameters:
    system_config: ""                   # system YAML (empty: config/system.yaml)
    port: "/dev/ttyUSB0"                # receiver port: a tty, a pty, or socket://host:port
    baud: 115200                        # baud rate [bit/s] (ignored by ptys and socket://)
    format: "auto"                      # auto | nmea | novatel | ubx (all decoded; a mismatch is a WARN)
    publish_raw: true                   # publish the receiver bytes as read on /gnss/raw
    leap_seconds: -1                    # GPS-UTC [s] if the receiver does not say; -1: system YAML
    accept_float_baseline: false        # publish RTK float baselines too (default fixed only)
    fix_frame_id: "gnss"                # frame_id of /gnss/fix
    baseline_frame_id: "gnss_enu"       # frame_id of /gnss/baseline
    heading_frame_id: "base_link"       # frame_id of /gnss/heading
    read_timeout_s: 0.05                # blocking read timeout of the port [s]
    backoff_initial_s: 0.25             # first reopen delay [s] (doubles per failure)
    backoff_max_s: 5.0                  # longest reopen delay [s]
    poll_period_s: 0.01                 # publish timer period [s]

# --- fusion: the GNSS/IMU EKF (noise and geometry: the system YAML's imu/gnss/fusion sections)
fusion:
  ros__parameters:
    system_config: ""                   # system YAML (empty: config/system.yaml)
    reliable: false                     # subscribe the sensor topics reliable (replays) instead of best-effort
    publish_tf: true                    # odom -> base_link on /tf at 100 Hz
    publish_map_to_odom: true           # identity map -> odom on /tf_static (false: a SLAM stack owns it)
    reorder_hold_s: 0.0                 # > 0: hold inputs [s] and process them in publication order
    map_frame: "map"
    odom_frame: "odom"
    base_frame: "base_link"
    earth_frame: "earth"
    gnss_frame: "gnss"

# --- georef: one PointCloud2 per scan in map and in the laser frame, with per-point sigma
georef:
  ros__parameters:
    system_config: ""                   # system YAML (empty: config/system.yaml); filters: its georef section
    calibration_file: ""                # calibration YAML (empty: the system YAML's); re-read when set
    reliable: false                     # subscribe /scan reliable (replays) instead of best-effort
    publish_laser_cloud: true           # also publish /points_laser
    map_frame: "map"
    base_frame: "base_link"
    laser_frame: "laser"
