"""Model mismatch of the controller: :class:`exo_control.mismatch.ModelMismatch` (defined there, ROS-free,
so the controller node builds the same wrong model as the offline runner; re-exported here, where
the runner and the sweeps import it)."""

from exo_control.mismatch import (MISMATCH_STREAM, SCALED_QUANTITIES, SCALED_SEGMENTS, ModelMismatch,
                                  scaled_params)

__all__ = ["MISMATCH_STREAM", "SCALED_QUANTITIES", "SCALED_SEGMENTS", "ModelMismatch", "scaled_params"]
