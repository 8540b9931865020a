# A few seconds for quick tests: 3 s standing, 6 m walking, in the default street.
extends: default.yaml
name: tiny
walk:
  legs:
    - {kind: stand, duration_s: 3.0}
    - {kind: straight, length_m: 6.0}
    - {kind: stand, duration_s: 1.0}
