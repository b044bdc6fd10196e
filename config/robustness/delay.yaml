# One factor of the robustness figures (make robustness: docs/figures/sweep_*.png; issue #12):
# the three laws at the paper's gains, M01 at 1.2 m/s, 20 Monte Carlo trials (initial offsets
# +/- 5 deg), 1 kHz unless the factor is the rate.
design: grid
subjects: [M01]
speeds: [1.2]
controllers: [pd, pd_g, ct]
trials: 20
seed: 0
noise_seed: 0
mismatch_seed: 0
factors:
  delay_periods: [0, 1, 2, 3]   # actuator delay, control periods at 1 kHz

