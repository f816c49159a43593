"""The published numbers the tables print beside lgm_lite's, as data in one module (docs/design.md, "The pipeline").

Sources: Stengel-Eskin, Hundt et al. (CoRL 2021), and for SPOT-Q the figures
quoted from Hundt et al. (2020, "Good Robot!") by this project's issue tracker.
"""

GOOD_ROBOT_SPOTQ = {
    "stack": "1.00 (Good Robot, <= 20k actions, GPU)",
    "row": "0.99 (Good Robot, <= 20k actions, GPU)",
}
"""Trial success of SPOT-Q in simulation, 4 blocks."""


PAPER_TABLE1 = {
    # (model, train, test): (block accuracy, IES in block lengths)
    ("unet", "rows", "rows"): (0.571, 2.4),
    ("transformer", "rows", "rows"): (0.848, 0.9),
    ("unet", "both", "rows"): (0.665, 1.2),
    ("transformer", "both", "rows"): (0.913, 0.6),
    ("unet", "stacks", "stacks"): (0.279, 1.0),
    ("transformer", "stacks", "stacks"): (0.815, 0.4),
    ("unet", "both", "stacks"): (0.752, 0.6),
    ("transformer", "both", "stacks"): (0.904, 0.4),
}
"""Table 1: VGP metrics for models trained on one task or both (§5.1)."""

PAPER_TABLE3 = {
    # (task, split design): (block accuracy, IES)
    ("stacks", "random"): (0.857, 0.4),
    ("rows", "random"): (0.891, 1.7),
    ("stacks", "unseen"): (0.848, 0.6),
    ("rows", "unseen"): (0.843, 1.3),
}
"""Table 3: TFMR on held-out (unseen) colour pairs against a random split of the same size (§4.3, §5.1)."""

BISK_TABLE6 = {
    # set: configurations, word types, tokens, utterances, mean utterance length (tokens)
    "bisk": {"configs": 100, "types": 1820, "tokens": 233544, "utterances": 12975, "mean_length": 18.0},
    "feasible": {"configs": 100, "types": 1434, "tokens": 133083, "utterances": 7398, "mean_length": 18.0},
}
"""Table 6 (App. C.2): the Bisk et al. data and its physically feasible subset; the filter removes
49.34%, 43.93% and 38.23% of train, dev and test (§4.4)."""
BISK_REMOVED = {"train": 0.4934, "dev": 0.4393, "test": 0.3823}
"""Fraction of each split the paper's feasibility filter removes (§4.4)."""

PAPER_TABLE2 = {
    # (task, model): (task success, colour success, mean actions over successful trials; None for NaN)
    ("rows", "rl-only"): (0.10, 0.312, 15.3),
    ("rows", "unet"): (0.10, 0.325, 19.2),
    ("rows", "transformer"): (0.53, 0.767, 12.3),
    ("stacks", "rl-only"): (0.00, 0.130, None),
    ("stacks", "unet"): (0.00, 0.152, None),
    ("stacks", "transformer"): (0.29, 0.786, 11.6),
}
"""Table 2: simulation metrics of the guided policy, 100 trials per cell (§5.1); "Actions" is NaN
where no trial succeeded."""
PAPER_B3_FAILURES = {"timeout after 30 actions": 0.6197, "toppled stack": 0.0704, "incorrect block ordering": 0.3099}
"""App. B.3: the causes of the TFMR stacking failures, as shares of the failed trials."""
PAPER_B3_WRONG_GRASPS = 0.2142
"""App. B.3: the share of TFMR stacking grasps that picked up the wrong block."""


PAPER_TABLE7 = {
    # (model, embedding, reconstruction loss, input, k): (block accuracy, IES); GloVe -> static, BERT -> contextual
    ("unet", "static", True, "state", 1): (0.553, 3.3),
    ("unet", "static", False, "state", 1): (0.565, 3.2),
    ("unet", "static", True, "image", 1): (0.536, 3.1),
    ("unet", "static", False, "image", 1): (0.634, 3.1),
    ("transformer", "static", True, "state", 4): (0.907, 2.2),
    ("transformer", "static", False, "state", 4): (0.928, 2.3),
    ("transformer", "static", True, "state", 2): (0.908, 2.3),
    ("transformer", "static", False, "state", 2): (0.884, 2.1),
    ("transformer", "contextual", True, "state", 4): (0.889, 2.6),
    ("transformer", "contextual", False, "state", 4): (0.905, 2.1),
    ("transformer", "contextual", True, "state", 2): (0.890, 2.4),
    ("transformer", "contextual", False, "state", 2): (0.787, 2.8),
    ("transformer", "static", True, "image", 4): (0.889, 3.4),
    ("transformer", "static", False, "image", 4): (0.855, 3.6),
    ("transformer", "static", True, "image", 2): (0.793, 3.2),
    ("transformer", "static", False, "image", 2): (0.887, 2.8),
    ("transformer", "contextual", True, "image", 4): (0.895, 3.5),
    ("transformer", "contextual", False, "image", 4): (0.721, 3.8),
    ("transformer", "contextual", True, "image", 2): (0.901, 3.3),
    ("transformer", "contextual", False, "image", 2): (0.837, 3.1),
}
"""Table 7 (App. C.5): every model on the full Bisk et al. data, test split."""

PAPER_TABLE8 = {
    # (model, embedding, reconstruction loss, input, k): (block accuracy, IES); GloVe -> static, BERT -> contextual
    ("unet", "static", True, "state", 1): (0.478, 3.1),
    ("unet", "static", False, "state", 1): (0.491, 3.1),
    ("unet", "static", True, "image", 1): (0.455, 3.0),
    ("unet", "static", False, "image", 1): (0.564, 3.0),
    ("transformer", "static", True, "state", 4): (0.882, 2.4),
    ("transformer", "static", False, "state", 4): (0.903, 2.4),
    ("transformer", "static", True, "state", 2): (0.891, 2.6),
    ("transformer", "static", False, "state", 2): (0.851, 2.4),
    ("transformer", "contextual", True, "state", 4): (0.868, 2.7),
    ("transformer", "contextual", False, "state", 4): (0.883, 2.2),
    ("transformer", "contextual", True, "state", 2): (0.884, 2.6),
    ("transformer", "contextual", False, "state", 2): (0.720, 3.0),
    ("transformer", "static", True, "image", 4): (0.863, 3.4),
    ("transformer", "static", False, "image", 4): (0.830, 3.7),
    ("transformer", "static", True, "image", 2): (0.757, 3.2),
    ("transformer", "static", False, "image", 2): (0.844, 3.0),
    ("transformer", "contextual", True, "image", 4): (0.883, 3.7),
    ("transformer", "contextual", False, "image", 4): (0.662, 3.7),
    ("transformer", "contextual", True, "image", 2): (0.885, 3.4),
    ("transformer", "contextual", False, "image", 2): (0.863, 3.5),
}
"""Table 8 (App. C.5): the same grid on the physically feasible subset."""

PAPER_TABLE4 = {
    # (model, embedding, input): (k, block accuracy, IES) of the paper's best model per row
    ("unet", "static", "state"): (1, 0.565, 3.2),
    ("unet", "static", "image"): (1, 0.634, 3.1),
    ("transformer", "static", "state"): (2, 0.884, 2.1),
    ("transformer", "static", "image"): (2, 0.887, 2.8),
    ("transformer", "contextual", "state"): (4, 0.905, 2.1),
    ("transformer", "contextual", "image"): (2, 0.836, 3.4),
}
"""Table 4 (§5.2): the best model per embedding and input, full Bisk et al. data."""

PAPER_TABLE5 = {
    # (model, embedding): (k, block accuracy, IES), image input, physically feasible subset
    ("unet", "static"): (1, 0.564, 3.0),
    ("transformer", "static"): (2, 0.844, 3.0),
    ("transformer", "contextual"): (2, 0.789, 3.6),
}
"""Table 5 (§5.2): image input on the physically feasible subset."""
