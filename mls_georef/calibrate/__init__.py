"""Extrinsic calibration of the laser in base_link from georeferenced reference planes
(Gauss-Helmert model with variance component estimation) and the calibration-field simulator.

Modules: observations (containers), ghm (the adjustment and its statistics), vce (Förstner's
variance component estimation), field (FIELD.yaml and the network simulator), survey (the
file-based input layer), report (Markdown + PNG), command (``mls calibrate``).
"""
