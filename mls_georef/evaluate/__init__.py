"""Evaluation of kinematic clouds against a reference: signed cloud-to-mesh distances, statistics,
two-pass precision and control-point residuals (the paper's Section 4). Pure core, no rclpy."""
