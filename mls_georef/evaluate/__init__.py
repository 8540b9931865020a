"""Evaluation of kinematic clouds against a reference: signed cloud-to-mesh distances, statistics,
two-pass precision and control-point residuals (the paper's Section 4). Pure core, no rclpy.

    from mls_georef.evaluate import evaluate_cloud, write_outputs, MeshReference, CloudReference
"""
from .c2m import C2MResult, MeshError, TriangleMesh, c2m
from .control import ControlPoints, control_residuals, read_control
from .evaluate import EvaluationResult, evaluate_cloud, write_outputs
from .io import Cloud, EvalInputError, read_cloud, read_mesh
from .reference import CloudReference, MeshReference, load_reference
from .stats import Region, StatsError, clipped, summary

__all__ = ["C2MResult", "MeshError", "TriangleMesh", "c2m", "ControlPoints", "control_residuals", "read_control",
           "EvaluationResult", "evaluate_cloud", "write_outputs", "Cloud", "EvalInputError", "read_cloud",
           "read_mesh", "CloudReference", "MeshReference", "load_reference", "Region", "StatsError", "clipped",
           "summary"]
