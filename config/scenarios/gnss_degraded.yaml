# The default walk with the GNSS errors that cause the paper's systematic shifts: a time-correlated
# (Gauss-Markov) part on top of the white noise, a float period and a short outage.
extends: default.yaml
name: gnss-degraded
gnss:
  gm_sigma_h_m: 0.015       # 1.5 cm per horizontal axis, correlated over a minute
  gm_sigma_v_m: 0.03
  gm_time_s: 60.0
  float_periods: [{start_s: 55.0, end_s: 65.0, sigma_h_m: 0.15, sigma_v_m: 0.3}]
  outages: [{start_s: 80.0, end_s: 84.0}]
  latency_max_s: 0.2        # late solutions (the contract allows up to 200 ms)
