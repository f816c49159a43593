"""SPOT-Q (Hundt et al. 2020, "Good Robot!"; this paper's §3 and App. A.3): learning *how* to act.

Pixel-wise Q-values for grasp and place at several gripper rotations, learned
with SPOT reward shaping (progress and trial rewards), common-sense masks,
situation removal and prioritised replay.
"""
