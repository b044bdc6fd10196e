"""exo_sim: the plant simulation, the paper's protocol and metrics, and the offline experiment.

Pure numerical core (no rclpy): :mod:`.simulate` (closed-loop integration, sampled or continuous
law), :mod:`.plant` (one subject's legs stepped one control period at a time), :mod:`.metrics`
(the paper's metrics), :mod:`.protocol` (offset seeding, metric window, effort convention as
typed values), :mod:`.experiment` (the Monte Carlo study, typed rows), :mod:`.report` (tables,
figures) and :mod:`.audit` (the fidelity audit, docs/fidelity.md). Only :mod:`.plant_node`
(the plant simulator node) imports rclpy.
"""
