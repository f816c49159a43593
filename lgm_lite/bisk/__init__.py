"""The Bisk et al. (AAAI-18) blocks data, as the paper uses it (§4.4, §5.2, App. C).

* :mod:`~lgm_lite.bisk.loader`: the v2 files (``{train,dev,test}set_v2.json.gz``), found, downloaded and checked;
* :mod:`~lgm_lite.bisk.examples`: one example per (move, instruction), moves of several blocks skipped (App. C.1);
* :mod:`~lgm_lite.bisk.grid`: the 64 x 64 top-down state grids and the grasp/place masks (§4.4);
* :mod:`~lgm_lite.bisk.port`: the states placed in the PyBullet world and rendered from above (§4.4, App. C.2);
* :mod:`~lgm_lite.bisk.feasibility`: the physical-feasibility filter (§4.4, App. C.2) and Table 6;
* :mod:`~lgm_lite.bisk.dataset`: :func:`load_bisk`, the samples the masker trains on (§5.2);
* :mod:`~lgm_lite.bisk.report`: Table 6 beside the paper's;
* :mod:`~lgm_lite.bisk.training`: the masker trained and tested on it, the cells of Tables 4, 5, 7, 8 (App. C.5);
* :mod:`~lgm_lite.bisk.seeds`: the seeds of one cell of Tables 7-8, chosen on one and averaged over all;
* :mod:`~lgm_lite.bisk.role_probe`: which MiniLM layer knows the block a command moves (``bisk probe``);
* :mod:`~lgm_lite.bisk.plots`: notebook 07's figures, the masker's dev curves among them.

The masker's Bisk code lives here, not in :mod:`lgm_lite.masker`: this stage comes after the masker, so it
imports the masker and never the reverse (docs/design.md, "Imports").
"""
