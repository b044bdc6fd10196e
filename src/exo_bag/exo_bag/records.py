"""Names of the stack's own MCAP Metadata records, shared by the writer and the reader."""

from __future__ import annotations

__all__ = ["RECORDING_METADATA_NAME", "RUN_METADATA_NAME"]

#: Name of the MCAP Metadata record that holds the run settings.
RECORDING_METADATA_NAME = "exo_recording"
RUN_METADATA_NAME = "exo_run"
