# A 10-minute walk for the `mls process` benchmark (bench/bench_process.py): the default street,
# 20 s standing for the alignment, then out and back along the street (42 m each way) again and
# again, turning on the spot at each end; cropped at 600 s.
extends: default.yaml
name: long-street-walk
duration_s: 600.0
walk:
  legs:
    - {kind: stand, duration_s: 20.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: turn, turn_deg: 180.0, duration_s: 4.0}
    - {kind: stand, duration_s: 2.0}
    - {kind: straight, length_m: 42.0}
    - {kind: stand, duration_s: 10.0}       # (the walk lasts 600.5 s; cropped at 600 s)
output:
  truth_points: false       # a bag without truth points, like a recorded one (and 1/3 the size)
