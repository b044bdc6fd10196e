"""exo_gait_player: gait data pipeline and desired-trajectory player.

The core of this package (every module except the ROS 2 node) is pure Python + numpy/scipy and
does not import rclpy:

- :mod:`.recording`  the common dataclass every reader returns (:class:`GaitRecording`)
- :mod:`.readers`    CSV (the project's format), OpenSim ``.mot`` / ``.sto``, C3D (Plug-in Gait)
- :mod:`.filtering`  zero-phase Butterworth low-pass with edge handling, gap filling
- :mod:`.grf`        ground reaction forces: force-plate readers (.mot + ExternalLoads xml, C3D)
                     and heel strikes / toe-offs from the vertical force
- :mod:`.events`     heel strikes detected from the kinematics, agreement with reference events
- :mod:`.fourier`    truncated Fourier series: fitting and analytic derivatives
- :mod:`.reference`  :class:`GaitReference`, the smooth periodic reference (save / load)
- :mod:`.pipeline`   :func:`process_recording`: recording (+ forces) -> reference + report, as
                     named stages
- :mod:`.default`    :func:`default_reference`: the embedded normative model (no external data)
- :mod:`.plotting`   ensemble figure (Agg backend)
- :mod:`.synthetic`  synthetic recordings from a reference (tests, trying the pipeline)
- :mod:`.cli`        ``exo-gait`` console command
"""

__version__ = "0.1.0"
