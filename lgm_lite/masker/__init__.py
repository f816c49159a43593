"""The masker (paper §3, Eq. (1)-(2), App. A.1-A.2): learning *where* to act from an image and a command.

Importing this package is cheap (no torch): the command line reads the names below to build its options.
"""

MODELS = ("transformer", "unet")
"""The Transformer of Eq. (1) and the LingUNet baseline."""
EMBEDDINGS = ("learned", "static", "contextual")
"""Learned from scratch; MiniLM's static input embeddings (for GloVe); MiniLM's contextual states (for BERT)."""
