"""exo_sim: the plant simulation, the paper's protocol and metrics, and the offline experiment.

Pure numerical core (no rclpy): :mod:`.simulate` (closed-loop integration, sampled or continuous
law), :mod:`.plant` (one subject's legs stepped one control period at a time), :mod:`.metrics`
(the paper's metrics), :mod:`.experiment` (the Monte Carlo study) and :mod:`.report` (tables,
figures). Only :mod:`.plant_node` (the plant simulator node) imports rclpy.
"""
