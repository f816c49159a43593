"""Guided manipulation (§5.1, App. B.1-B.3): the masker's masks combined with SPOT-Q's Q maps, Q' = M ⊙ Q.

* :mod:`~lgm_lite.guide.fusion`: App. B.1's block selection and thresholding, and Q'.
* :mod:`~lgm_lite.guide.maskers`: where the masks come from (a trained masker, the reference masks, or none).
* :mod:`~lgm_lite.guide.agent`: one command, one grasp or place at a time.
* :mod:`~lgm_lite.guide.trials`: the language-guided trials and Table 2's metrics.
* :mod:`~lgm_lite.guide.report`: Table 2 beside the paper's; :mod:`~lgm_lite.guide.widgets`: the command panel.

Importing this package is cheap (no torch): the command line reads the names below to build its options.
"""

GUIDE_TASKS = ("stacks", "rows")
GUIDE_MODELS = ("rl-only", "unet", "transformer", "reference")
"""Table 2's RL only, UNet and TFMR, plus the simulator's reference masks (a diagnostic)."""
TABLE2_MODELS = ("rl-only", "unet", "transformer")
