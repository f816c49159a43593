"""The shifted (simulated) camera of lgm_lite/world/domain.py (issue 28, point 1): each effect on made-up views,
its seeding, and its place in BlockWorld."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lgm_lite.provenance import REPO_ROOT
from lgm_lite.world import BlockWorld
from lgm_lite.world.camera import CAMERA_HEIGHT, Observation
from lgm_lite.world.domain import GRIPPER_HEIGHT, LABEL, ShiftedDomain, make_domain
from lgm_lite.world.errors import WorldError
from lgm_lite.world.geometry import Workspace

N = 224
SPOTQ_STACK = REPO_ROOT / "data" / "checkpoints" / "spotq_stack"
WS = Workspace()
QUIET = dict(speckle_at_1m=0.0, sensor_noise=0.0, arm_in_view=0.0, table_texture=0.0, blur_sigma=0.0,
             plane_tilt_deg=0.0, plane_offset=0.0, white_balance=0.0, exposure_stops=0.0, vignetting=0.0,
             depth_step_at_1m=0.0, edge_hole_rate=0.0, shadow_pixels=0)  # fmt: skip
"""Every effect off: the tests turn on one at a time."""


def _view(height: float = 0.05) -> Observation:
    """A grey table with one raised square block (rows and columns 100-130) of ``height`` metres."""
    depth = np.zeros((N, N), np.float32)
    depth[100:130, 100:130] = height
    ids = np.full((N, N), -1, np.int16)
    ids[100:130, 100:130] = 0
    colour = np.full((N, N, 3), 128, np.uint8)
    colour[100:130, 100:130] = (200, 40, 40)
    return Observation(colour, depth, ids)


def _seen(**effects) -> tuple[Observation, Observation]:
    domain = ShiftedDomain(seed=1, **{**QUIET, **effects})
    clean = _view()
    return clean, domain.apply(clean, domain.scene(5, WS), frame=0, scene_seed=5)


def test_with_every_effect_off_the_view_is_the_renderers():
    clean, seen = _seen()
    assert np.array_equal(seen.color, clean.color) and np.allclose(seen.depth, clean.depth, atol=1e-6)


def test_depth_quantisation_grows_with_range_squared():
    domain = ShiftedDomain(**{**QUIET, "depth_step_at_1m": 0.002})
    heights = np.linspace(0, 0.5, N * N, dtype=np.float32).reshape(N, N)
    measured = domain._sensor_depth(heights, np.zeros((N, N), np.float32))
    near, far = measured[heights > 0.45], measured[heights < 0.05]  # range 0.5-0.55 m against 0.95-1 m
    near_steps, far_steps = np.diff(np.unique(near)), np.diff(np.unique(far))
    assert np.median(far_steps) == pytest.approx(0.002 * 0.975**2, rel=0.1)
    assert np.median(near_steps) == pytest.approx(0.002 * 0.525**2, rel=0.15)


def test_speckle_grows_with_range():
    domain = ShiftedDomain(**{**QUIET, "speckle_at_1m": 0.002})
    normal = np.random.default_rng(0).standard_normal((N, N)).astype(np.float32)
    table = domain._sensor_depth(np.zeros((N, N), np.float32), normal)
    raised = domain._sensor_depth(np.full((N, N), 0.4, np.float32), normal) - 0.4
    assert table.std() == pytest.approx(0.002, rel=0.05)
    assert raised.std() == pytest.approx(0.002 * (CAMERA_HEIGHT - 0.4) ** 2, rel=0.05)


def test_holes_at_edges_and_the_projectors_shadow_but_not_inside_the_block():
    _, seen = _seen(edge_hole_rate=1.0, shadow_pixels=3)
    assert (seen.depth[100, 100:130] == 0).all() and (seen.depth[129, 100:130] == 0).all()  # the edges
    assert (seen.depth[110, 130:133] == 0).all()  # the band right of the block's right edge: unlit
    assert (seen.depth[105:125, 105:125] > 0).all()  # the top face is measured
    _, some = _seen(edge_hole_rate=0.5)
    share = (some.depth[100, 101:129] == 0).mean()
    assert 0.2 < share < 0.8


def test_the_table_plane_is_tilted_and_offset():
    domain = ShiftedDomain(seed=3, **{**QUIET, "plane_tilt_deg": 1.0, "plane_offset": 0.004})
    shift = domain.scene(0, WS)
    seen = domain.apply(_view(0.2), shift, 0, 0)
    plane = seen.depth[:, :90]  # table pixels left of the block (0 where the plane dips below the table)
    assert plane.max() > 0 and not np.allclose(plane, plane[0, 0])
    expected = np.tan(shift.tilt[0]) * WS.size  # the rise across the image from the x tilt
    assert abs(float(shift.plane[112, -1] - shift.plane[112, 0])) == pytest.approx(abs(expected), rel=0.02)


def test_light_differs_per_scene_and_vignetting_darkens_the_corners():
    domain = ShiftedDomain(seed=0, **{**QUIET, "white_balance": 0.1, "exposure_stops": 0.3})
    means = [domain.apply(_view(), domain.scene(s, WS), 0, s).color[:50, :50].reshape(-1, 3).mean(0) for s in range(4)]
    assert len({tuple(np.round(m)) for m in means}) == 4  # each scene its own white balance and exposure
    _, seen = _seen(vignetting=0.3)
    assert seen.color[0, 0].mean() < seen.color[112, 60].mean() - 20  # corners lose most


def test_blur_spreads_an_edge_and_noise_varies_per_frame():
    _, seen = _seen(blur_sigma=1.0)
    assert 128 < seen.color[115, 99, 0] < 200 and 40 < seen.color[115, 100, 1] < 128  # the edge is soft
    domain = ShiftedDomain(seed=2, **{**QUIET, "sensor_noise": 3.0})
    shift = domain.scene(0, WS)
    a, b = (domain.apply(_view(), shift, f, 0).color.astype(float) for f in (0, 1))
    assert 2.0 < (a - 128)[:50, :50].std() < 4.0 and not np.array_equal(a, b)


def test_the_table_is_textured_and_the_blocks_are_not():
    _, seen = _seen(table_texture=10.0)
    assert seen.color[:90, :90, 0].std() > 2 and seen.color[105:125, 105:125].reshape(-1, 3).std(0).max() == 0


def test_the_gripper_or_its_shadow_comes_in_at_an_edge():
    domain = ShiftedDomain(seed=0, **{**QUIET, "arm_in_view": 1.0})
    kinds = set()
    for scene in range(12):
        shift = domain.scene(scene, WS)
        seen = domain.apply(_view(), shift, 0, scene)
        kind, edge, _ = shift.arm
        kinds.add(kind)
        border = [seen.depth[0], seen.depth[:, 0], seen.depth[-1], seen.depth[:, -1]][edge]
        if kind == "gripper":
            assert (border == GRIPPER_HEIGHT).any()  # tall in the heightmap, at its edge
        else:
            colour = [seen.color[0], seen.color[:, 0], seen.color[-1], seen.color[:, -1]][edge]
            assert colour.min() < 100 and np.allclose(seen.depth, _view().depth, atol=1e-6)  # darker, no height
    assert kinds == {"gripper", "shadow"}


def test_seeded_and_deterministic_in_a_world(tmp_path):
    with BlockWorld(seed=4, num_blocks=5, domain="shifted") as a, BlockWorld(seed=4, num_blocks=5,
                                                                             domain="shifted") as b:  # fmt: skip
        first, again = a.observe(), b.observe()
        assert np.array_equal(first.color, again.color) and np.array_equal(first.depth, again.depth)
        assert not np.array_equal(a.observe().color, first.color)  # the next frame has its own noise
        with BlockWorld(seed=4, num_blocks=5) as sim:
            ideal = sim.observe()
            assert not np.array_equal(ideal.color, first.color)
            assert a.colors == sim.colors and a.block_states()[0].position == sim.block_states()[0].position


def _block_errors(domain: ShiftedDomain, seeds: range) -> list[float]:
    """How far (m) each block's centre is from where the training renderer shows it, through ``domain``."""
    errors = []
    for seed in seeds:
        with BlockWorld(seed=seed, num_blocks=4, domain=domain) as w, BlockWorld(seed=seed, num_blocks=4) as s:
            seen, ideal = w.observe().ids, s.observe().ids
            errors += [float(np.linalg.norm(np.argwhere(seen == k).mean(0) - np.argwhere(ideal == k).mean(0)))
                       * WS.resolution for k in range(4)]  # fmt: skip
    return errors


def test_the_rigs_pose_is_off_by_about_a_centimetre_and_calibration_brings_it_to_millimetres():
    raw = _block_errors(ShiftedDomain(calibrate=False), range(4))
    calibrated = _block_errors(ShiftedDomain(), range(4))
    assert 0.006 < np.median(raw) < 0.04  # the mount's error: about a centimetre, the same in every scene
    assert np.median(calibrated) < 0.004 and np.median(calibrated) < np.median(raw) / 2  # jitter and residual
    rig_a, rig_b = ShiftedDomain(seed=3).rig_error(), ShiftedDomain(seed=3).rig_error()
    assert np.array_equal(rig_a[0], rig_b[0]) and not np.array_equal(rig_a[0], ShiftedDomain(seed=4).rig_error()[0])


def test_the_rigid_fit_recovers_a_known_rotation_and_shift():
    from lgm_lite.world.calibration import fit_rigid

    nominal = np.array([[r, c] for r in (-50.0, 0.0, 50.0) for c in (-50.0, 0.0, 50.0)])
    angle = np.radians(1.3)
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    fitted, t, residual = fit_rigid(nominal, nominal @ rot.T + [3.5, -7.25])
    assert fitted == pytest.approx(angle) and t == pytest.approx([3.5, -7.25]) and residual < 1e-9


def test_calibration_reads_only_the_images_and_is_skipped_without_a_pose_error():
    from lgm_lite.world.calibration import calibrate

    a, b = calibrate(ShiftedDomain(seed=2), WS), calibrate(ShiftedDomain(seed=2), WS)
    assert a == b and a.residual_px < 3  # deterministic, and a close fit over the nine targets
    still = ShiftedDomain(**{**QUIET, "pose_shift": 0.0, "pose_turn_deg": 0.0, "pose_jitter": 0.0,
                             "pose_jitter_deg": 0.0})  # fmt: skip
    clean = _view()
    assert still.calibrated(clean, WS) is clean


def test_bad_domains_and_parameters_are_one_line():
    with pytest.raises(WorldError, match="observation domain 'real' is unknown; expected one of sim, shifted"):
        BlockWorld(seed=0, domain="real")
    with pytest.raises(WorldError, match="blur_sigma=nan"):
        ShiftedDomain(blur_sigma=float("nan"))
    with pytest.raises(WorldError, match="probabilities"):
        ShiftedDomain(arm_in_view=2.0)
    assert make_domain("sim") is None and make_domain(None) is None
    assert dataclasses.replace(ShiftedDomain(), seed=3).seed == 3 and "simulated" in LABEL


def test_world_domain_and_spotq_eval_on_the_shifted_camera(capsys):
    import json

    from tests.cli_helpers import run_main

    code, out, err = run_main(["world", "domain", "--scenes", "2", "--frames", "2", "--json", "--no-progress"], capsys)
    metrics = json.loads(out.strip().splitlines()[-1])
    assert code == 0 and metrics["domain"] == LABEL and metrics["apply_ms_median"] > 0
    assert 0 < metrics["block_hole_share"] < 1 and metrics["depth_error_mm_mean"] > 0
    code, out, err = run_main(["spotq", "eval", "--task", "stack", "--checkpoint", str(SPOTQ_STACK),
                               "--trials", "1", "--domain", "shifted", "--json", "--no-progress"], capsys)  # fmt: skip
    assert code == 0, err
    assert json.loads(out.strip().splitlines()[-1])["domain"] == LABEL


def test_only_leaves_the_named_effects_on_and_the_rest_off():
    from lgm_lite.world.domain import EFFECTS

    full = ShiftedDomain(seed=2)
    holes = full.only(["holes"])
    assert (holes.edge_hole_rate, holes.shadow_pixels) == (full.edge_hole_rate, full.shadow_pixels)
    others = [param for name, params in EFFECTS.items() if name != "holes" for param in params]
    assert all(getattr(holes, param) == 0 for param in others) and holes.seed == 2
    clean = _view()
    seen = holes.apply(clean, holes.scene(5, WS), frame=0, scene_seed=5)
    assert np.array_equal(seen.color, clean.color)  # no colour effect is on
    assert (seen.depth == 0).sum() > (clean.depth == 0).sum()  # but the holes are
    quiet = full.only([])
    assert np.array_equal(quiet.apply(clean, quiet.scene(5, WS), 0, 5).color, clean.color)
    with pytest.raises(WorldError, match="effect 'glare' is unknown; expected some of quantisation"):
        full.only(["glare"])
    with pytest.raises(WorldError, match="effects were given for the sim domain"):
        make_domain("sim", effects=["holes"])


def test_spotq_eval_effects_are_checked_before_the_trials(capsys):
    from tests.cli_helpers import run_main

    base = ["spotq", "eval", "--task", "stack", "--checkpoint", str(SPOTQ_STACK), "--trials", "1", "--no-progress"]
    code, _, err = run_main([*base, "--effects", "holes"], capsys)
    assert code == 2 and len(err) == 1 and "effects belong to the shifted camera" in err[0]
    code, _, err = run_main([*base, "--domain", "shifted", "--effects", "glare"], capsys)
    assert code == 2 and len(err) == 1 and "'glare' is unknown" in err[0]


def test_spotq_fine_tune_starts_from_the_checkpoint_and_learns_through_the_shifted_camera(tmp_path, capsys):
    import json

    import torch
    from safetensors.torch import load_file

    from lgm_lite.spotq.checkpoint import load_checkpoint
    from lgm_lite.spotq.network import QNet
    from lgm_lite.spotq.train import TrainConfig, start_from
    from tests.cli_helpers import run_main

    out = tmp_path / "ft"
    args = ["spotq", "train", "--task", "stack", "--actions", "3", "--from", str(SPOTQ_STACK), "--domain", "shifted",
            "--epsilon-start", "0.1", "--checkpoint-every", "100", "--out", str(out), "--no-progress"]  # fmt: skip
    code, _, err = run_main(args, capsys)
    assert code == 0, err
    config = json.loads((out / "checkpoint" / "state.json").read_text())["config"]
    assert config["domain"] == "shifted" and config["epsilon_start"] == 0.1 and len(config["init_sha256"]) == 64
    shipped, _ = load_checkpoint(SPOTQ_STACK)
    net = QNet(width=16)
    started = start_from(net, TrainConfig(task="stack", actions=1, init_from=str(SPOTQ_STACK)))
    assert started.init_sha256 == config["init_sha256"]
    assert all(torch.equal(net.state_dict()[k], v) for k, v in shipped.state_dict().items())
    tuned = load_file(next((out / "checkpoint").glob("model_*.safetensors")))
    assert any(not torch.equal(tuned[k], v) for k, v in shipped.state_dict().items())  # 3 actions of learning
    # the start is checked before the folder is made: a checkpoint of another task is one line, no folder
    code, _, err = run_main([*args[:3], "row", *args[4:-3], "--out", str(tmp_path / "row"), "--no-progress"], capsys)
    assert code == 2 and len(err) == 1 and "trained for task 'stack'; expected 'row'" in err[0]
    assert not (tmp_path / "row").exists()
    code, _, err = run_main([*args[:-3], "--out", str(out), "--resume", "--domain", "sim", "--no-progress"], capsys)
    assert code == 2 and "does not match the run's domain shifted" in err[0]



def test_commands_build_records_through_the_shifted_camera(tmp_path):
    from lgm_lite.commands.build import build_command, build_dataset, default_pairs
    from lgm_lite.commands.dataset import read_examples

    sim = build_dataset("stacks", tmp_path / "sim", seed=3, source="oracle", pairs=4, progress=False)
    shifted = build_dataset("stacks", tmp_path / "shifted", seed=3, source="oracle", pairs=4, progress=False,
                            domain="shifted")  # fmt: skip
    assert sim["domain"] == "sim" and shifted["domain"] == LABEL and "--domain shifted" in shifted["command"]
    a, _ = read_examples(tmp_path / "sim", "train")
    b, meta = read_examples(tmp_path / "shifted", "train")
    assert meta["domain"] == LABEL and list(a["command"]) == list(b["command"])  # the same scenes and commands
    assert not np.array_equal(a["color"], b["color"])  # seen through another camera
    assert default_pairs("rows", "shifted") == default_pairs("stacks", "shifted") == 748
    assert "--pairs" not in build_command("rows", 0, "spotq", 748, domain="shifted")
    with pytest.raises(ValueError, match="domain 'real' is unknown"):
        build_dataset("stacks", tmp_path / "x", seed=3, source="oracle", pairs=4, progress=False, domain="real")


def test_the_notebooks_pictures_of_the_effects(tmp_path):
    import json

    from lgm_lite.viz import domains

    views = domains.effect_views(seed=2, groups={"holes": ("holes",), "arm": ("arm",)})
    assert list(views) == ["sim", "holes", "arm", "shifted"]
    assert np.array_equal(views["holes"].color, views["sim"].color)  # holes touch the depth only
    assert (views["holes"].depth == 0).sum() > (views["sim"].depth == 0).sum()
    offsets = domains.block_offsets(views)
    assert offsets["sim"] == 0 and offsets["holes"] == 0 and 0 < offsets["shifted"] < 10  # mm, calibrated
    masks = {name: np.zeros((N, N)) for name in views}
    assert len(domains.show_effects(views, masks, "stack the red block on the blue block").axes) == 16
    record = {"metrics": {"trial_success": 0.85, "trials": 20}, "git_commit": "abcdef0123"}
    (tmp_path / "spotq_stack_eval_shifted.json").write_text(json.dumps(record))
    table = domains.spotq_transfer_markdown(tmp_path)
    assert "| simulation policy, shifted camera (zero-shot) | 0.85 (20 trials, abcdef0) | not run |" in table
