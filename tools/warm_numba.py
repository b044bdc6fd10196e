"""Compile (or load from numba's disk cache) every compiled function of the loop once, before the
test suite starts: the engine's kernel, the registered laws' dispatch, the plant's step and the
coupled plant's kernels (its whole-loop one included).

Why: the first compile after a fresh clone or an edit of a loop source takes minutes on a loaded
2-core machine; done here, it is never charged to a test that starts node processes and waits for
them on observed events (each node would otherwise compile the same code at once). Prints what it
did and the seconds it took (numba's cache decides whether that was a compile or a load).
"""

from __future__ import annotations

import sys
import time

import numpy as np


def main() -> int:
    t0 = time.perf_counter()
    from exo_control.laws import LAW_NAMES, make_law
    from exo_control.laws.registry import LAWS
    from exo_dynamics import ExoModel
    from exo_gait_player.default import default_reference
    from exo_sim import plant
    from exo_sim.disturbances import Disturbances
    from exo_sim.fast import simulate_compiled
    from exo_sim.simulate import simulate
    from exo_sim.simulate import SimSettings

    model = ExoModel.from_subject("M01")
    ref = default_reference(1.2)
    law = make_law("ct", model)
    law.warm_up()                                   # the registry's dispatch (every law's branch)
    plant.warm_up()                                 # the plant node's compiled period
    q0, qd0, _ = ref.evaluate(0.0)
    for settings, d in ((SimSettings(), None), (SimSettings(), Disturbances(delay_periods=1, position_noise_sd_rad=1e-3, velocity_estimate=True,
                                                                            velocity_estimate_cutoff_hz=50.0,
                                                                            torque_bandwidth_hz=30.0)),
                        (SimSettings(mode="continuous"), None)):
        simulate_compiled(model.leg_dynamics(), law, ref.evaluate, q0[None], qd0[None], 0.02, settings,
                          disturbances=d)
    for name in LAW_NAMES:                          # each law's own pieces, on both paths
        other = make_law(name, model)
        for run in (simulate, simulate_compiled):
            run(model.leg_dynamics(), other, ref.evaluate, q0[None], qd0[None], 0.02, SimSettings())
    from exo_sim.coupled_plant import coupled_plant_of, warm_up_coupled

    warm_up_coupled(coupled_plant_of(model, "", ref.evaluate))  # the coupled plant's kernels (issue #23)
    from exo_human import CoupledPlant, CoupledSettings, HumanParams, run_trials

    run_trials(CoupledPlant(model.subject, HumanParams.load()), law, ref, np.zeros((1, 6)), duration=0.02,
               settings=CoupledSettings(engine="compiled"))   # the coupled whole-loop kernel
    print(f"warm_numba: {len(LAWS)} registered laws, the engine, the plant's step and the coupled plant ready in "
          f"{time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
