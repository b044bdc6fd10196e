"""exo_bringup: starts the stack's node graph (``exo-bringup``; ``launch/exo_bringup.launch.py``)."""
