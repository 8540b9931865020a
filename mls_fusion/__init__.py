"""mls_fusion: the GNSS/IMU fusion of mls (no ROS in here; the node is a thin shell on top).

- :mod:`mls_fusion.filter`: :class:`~mls_fusion.filter.FusionFilter`, the error-state EKF
  (quaternion attitude; position, velocity, attitude error, gyro/accelerometer biases and scale
  factors) with RTK position (lever arm), compass baseline, magnetometer heading and ZUPT updates,
  delayed measurements applied at their own epoch, and causal or fixed-lag outputs on the 10 ms grid.
  ``add_imu / add_imu_increments / add_gnss / add_baseline / add_mag`` take plain numbers with int ns
  stamps; ``poll_outputs()`` / ``output_at(t_ns)`` give :class:`~mls_fusion.filter.FusionOutput`.
- :mod:`mls_fusion.params`: ``FUSION_SCHEMA`` (the ``fusion:`` section of the system YAML) and
  :func:`~mls_fusion.params.params_from_system`.
- :mod:`mls_fusion.offline`: :func:`~mls_fusion.offline.run_bag` (forward filter in arrival order,
  then RTS) -> :class:`~mls_fusion.offline.FusionResult`; :mod:`mls_fusion.smoother` the RTS pass;
  :mod:`mls_fusion.evaluation` ``errors_against_truth``.
- :mod:`mls_fusion.live`: :class:`~mls_fusion.live.InputBatcher`, how the node holds raw inputs until
  an output falls due (one burst of work per output); :mod:`mls_fusion.output` map positions and
  trajectories of filter records.
- :mod:`mls_fusion.kernels`: the numba strapdown, covariance and output kernels; :mod:`mls_fusion.models`
  the measurement models; :mod:`mls_fusion.kfgins` the adapter for KF-GINS text data.
"""
