"""The published numbers that lgm_lite's tables print beside its own (DESIGN.md: one module, data only).

Sources: Stengel-Eskin, Hundt et al. (CoRL 2021), and for SPOT-Q the figures
quoted from Hundt et al. (2020, "Good Robot!") by this project's issue tracker.
"""

GOOD_ROBOT_SPOTQ = {
    "stack": "1.00 (Good Robot, <= 20k actions, GPU)",
    "row": "0.99 (Good Robot, <= 20k actions, GPU)",
}
"""Trial success of SPOT-Q in simulation, 4 blocks."""

