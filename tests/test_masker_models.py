"""The masker's building blocks: shapes, R, positional encodings, the loss, and the VGP metrics."""

import numpy as np
import pytest
import torch

from lgm_lite.masker.embeddings import CommandEncoder, Vocabulary, words
from lgm_lite.masker.metrics import argmax_location, block_accuracy, bootstrap_interval, chosen_block, ies
from lgm_lite.masker.transformer import (
    TransformerConfig,
    TransformerMasker,
    loss_eq2,
    patchify,
    sinusoidal_encoding,
    to_pixels,
    unpatchify,
)
from lgm_lite.masker.unet import UNetConfig, UNetMasker

TINY = TransformerConfig(image_size=32, patch=8, hidden=32, ff=64, heads=4, shared_layers=1, split_layers=1,
                         embed_dim=16, dropout=0.0)  # fmt: skip


def test_transformer_output_shapes():
    model = TransformerMasker(TINY)
    out = model(torch.randn(3, 4, 32, 32), torch.randn(3, 5, 16), torch.zeros(3, 5, dtype=torch.bool))
    assert out["grasp_mask"].shape == (3, 2, 4, 4)
    assert out["place_state"].shape == (3, TINY.num_classes, 4, 4)


def test_unet_output_shapes():
    model = UNetMasker(UNetConfig(image_size=32, width=8, levels=3, lstm_hidden=8, embed_dim=16))
    out = model(torch.randn(2, 4, 32, 32), torch.randn(2, 6, 16))
    assert out["grasp_mask"].shape == (2, 2, 32, 32)
    assert out["grasp_state"].shape == (2, 9, 32, 32)


def test_wrong_image_shape_is_a_clear_error():
    model = TransformerMasker(TINY)
    with pytest.raises(ValueError, match=r"images have shape \(3, 32, 32\); expected \(4, 32, 32\)"):
        model(torch.randn(1, 3, 32, 32), torch.randn(1, 5, 16))
    with pytest.raises(ValueError, match=r"expected \(4, 32, 32\)"):
        model(torch.randn(1, 4, 64, 64), torch.randn(1, 5, 16))


def test_patchify_and_r_map_patches_to_their_pixels():
    img = torch.arange(2 * 16 * 16, dtype=torch.float32).reshape(1, 2, 16, 16)
    tiles = patchify(img, 4)
    assert tiles.shape == (1, 16, 2 * 4 * 4)
    # the second patch (row 0, col 1) holds pixels rows 0-3, cols 4-7 of each channel
    assert torch.equal(tiles[0, 1, :16], img[0, 0, 0:4, 4:8].reshape(-1))
    values = torch.arange(16, dtype=torch.float32).reshape(1, 16, 1)
    full = unpatchify(values, grid=4, patch=4)
    assert full.shape == (1, 1, 16, 16)
    assert (full[0, 0, 0:4, 4:8] == 1).all() and (full[0, 0, 12:16, 12:16] == 15).all()
    assert torch.equal(to_pixels(values.transpose(1, 2).reshape(1, 1, 4, 4), 16), full)


def test_sinusoidal_encoding_is_bounded_distinct_and_fixed():
    enc = sinusoidal_encoding(50, 32)
    assert enc.shape == (50, 32)
    assert enc.abs().max() <= 1.0 + 1e-6
    assert torch.allclose(enc[0, 0::2], torch.zeros(16)) and torch.allclose(enc[0, 1::2], torch.ones(16))
    assert len({tuple(r.round(decimals=4).tolist()) for r in enc}) == 50
    assert torch.equal(enc, sinusoidal_encoding(50, 32))


def test_loss_falls_on_a_tiny_batch():
    torch.manual_seed(0)
    model = TransformerMasker(TINY)
    images, tokens = torch.randn(4, 4, 32, 32), torch.randn(4, 5, 16)
    targets = {f"{t}_mask": torch.zeros(4, 32, 32) for t in ("grasp", "place")}
    targets.update({f"{t}_state": torch.zeros(4, 32, 32, dtype=torch.long) for t in ("grasp", "place")})
    targets["grasp_mask"][:, 8:16, 8:16] = 1
    targets["place_mask"][:, 16:24, 0:8] = 1
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    first = None
    for _ in range(60):
        loss = loss_eq2(model(images, tokens), targets)
        first = first if first is not None else loss.item()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < 0.3 * first


def test_patch_level_loss_equals_the_pixel_level_loss_of_eq2():
    torch.manual_seed(1)
    out = {f"{t}_mask": torch.randn(2, 2, 4, 4) for t in ("grasp", "place")}
    out.update({f"{t}_state": torch.randn(2, 9, 4, 4) for t in ("grasp", "place")})
    targets = {f"{t}_mask": (torch.rand(2, 32, 32) > 0.8).long() for t in ("grasp", "place")}
    targets.update({f"{t}_state": torch.randint(0, 9, (2, 32, 32)) for t in ("grasp", "place")})
    per_pixel = {k: to_pixels(v, 32) for k, v in out.items()}
    assert loss_eq2(out, targets, 0.1, 5.0).item() == pytest.approx(loss_eq2(per_pixel, targets, 0.1, 5.0).item())
    # and the pixel-level value is torch's weighted cross-entropy
    reference = sum(
        torch.nn.functional.cross_entropy(per_pixel[f"{t}_mask"], targets[f"{t}_mask"], weight=torch.tensor([1.0, 5.0]))
        + 0.1 * torch.nn.functional.cross_entropy(per_pixel[f"{t}_state"], targets[f"{t}_state"])
        for t in ("grasp", "place")
    )
    assert loss_eq2(per_pixel, targets, 0.1, 5.0).item() == pytest.approx(reference.item(), rel=1e-5)


# -- metrics -----------------------------------------------------------------------------------
def test_block_accuracy_on_hand_made_masks():
    ids = np.full((20, 20), -1)
    ids[2:6, 2:6] = 0
    ids[10:14, 10:14] = 1
    scores = np.zeros((20, 20))
    scores[0, 0] = 9.0  # the global maximum is on the table: it must be ignored
    scores[11, 11] = 5.0
    assert chosen_block(scores, ids) == 1
    assert block_accuracy(scores, ids, 1) and not block_accuracy(scores, ids, 0)
    tie = np.zeros((20, 20))
    tie[4:8, 4:8] = 1.0  # a patch-sized tie, mostly over block 0
    assert chosen_block(tie, ids) == 0


def test_bootstrap_interval_brackets_the_mean_and_narrows_with_more_examples():
    values = np.array([0.2, 0.3, 1.5, 0.25, 0.4, 2.0, 0.3, 0.35])
    low, high = bootstrap_interval(values)
    assert low < values.mean() < high and values.min() <= low and high <= values.max()
    assert bootstrap_interval(values) == (low, high), "seeded: the same values give the same interval"
    wide, narrow = high - low, np.subtract(*bootstrap_interval(np.tile(values, 16))[::-1])
    assert narrow < wide / 2  # 16 times the examples: about a quarter of the width
    assert bootstrap_interval([0.5, 0.5]) == (0.5, 0.5)
    with pytest.raises(ValueError, match="no values to resample"):
        bootstrap_interval([])


def test_ies_on_hand_made_masks():
    scores = np.zeros((224, 224))
    scores[100:108, 100:108] = 1.0  # a patch: its centre is (103.5, 103.5)
    assert argmax_location(scores) == (103.5, 103.5)
    assert ies(scores, (103.5, 103.5)) == pytest.approx(0.0)
    # 25 pixels (one block length at 2 mm/pixel) to the right
    assert ies(scores, (103.5, 128.5)) == pytest.approx(1.0)
    assert ies(scores, (103.5 + 15, 103.5 + 20)) == pytest.approx(1.0)


# -- embeddings -----------------------------------------------------------------------------------
def test_learned_vocabulary_counts_unknown_words_and_rejects_empty_commands():
    vocab = Vocabulary.from_commands(["stack the red block on the blue block"])
    ids = vocab.encode("stack the pink block on the blue block")
    assert ids[2] == 1 and vocab.unknown["pink"] == 1
    encoder = CommandEncoder("learned", vocab, dim=16)
    x, pad = encoder(["stack the red block", "stack the red block on the blue block"])
    assert x.shape == (2, 8, 16) and pad[0, 4:].all() and not pad[1].any()
    with pytest.raises(ValueError, match="command '  ' is empty"):
        words("  ")
    with pytest.raises(ValueError, match="unknown embedding 'glove'"):
        CommandEncoder("glove", vocab)


def test_minilm_static_and_contextual_embeddings_load_offline():
    static = CommandEncoder("static")
    x, pad = static(["stack the red block on the blue block"])
    assert x.shape[0] == 1 and x.shape[2] == 384 and not pad.any()
    contextual = CommandEncoder("contextual")
    a, _ = contextual(["stack the red block on the blue block"])
    b, _ = contextual(["stack the blue block on the red block"])
    assert a.shape == b.shape
    # the same word in another context gets another vector: the encoder is contextual
    assert not torch.allclose(a[0, 3], b[0, 6])


def test_contextual_features_precomputed_in_batches_match_one_at_a_time():
    commands = ["stack the red block on the blue block", "move the green block next to the yellow block",
                "put the adidas block to the left of bmw"]  # fmt: skip
    batched = CommandEncoder("contextual")
    assert batched.precompute(commands + commands[:1]) == 3
    assert batched.precompute(commands) == 0, "cached commands are not encoded again"
    a, padding = batched(commands)
    one_at_a_time = CommandEncoder("contextual")
    for i, command in enumerate(commands):  # the shortest is the most padded in its batch
        b = one_at_a_time._context(command)
        assert not padding[i, : len(b)].any() and padding[i, len(b) :].all()
        assert torch.allclose(a[i, : len(b)], b, atol=1e-4), f"padding changed the features of {command!r}"
    assert CommandEncoder("static").precompute(commands) == 0, "only the contextual encoder caches features"
    with pytest.raises(ValueError):
        batched.precompute(["  "])


def test_contextual_features_come_from_the_chosen_minilm_layer_and_the_card_keeps_it(tmp_path):
    from lgm_lite.masker.embeddings import MINILM_LAYERS, MiniLM
    from lgm_lite.masker.model import Masker, load_masker, save_masker

    command = "put the adidas block to the left of bmw"
    minilm = MiniLM()
    enc = minilm.tokenizer(command, return_tensors="pt")
    with torch.no_grad():
        states = minilm.model(**enc, output_hidden_states=True).hidden_states
    assert len(states) == MINILM_LAYERS + 1
    assert torch.allclose(CommandEncoder("contextual")._context(command), states[-1][0], atol=1e-5)
    third = CommandEncoder("contextual", layer=3)
    third.precompute([command])
    assert torch.allclose(third._context(command), states[3][0], atol=1e-5)
    assert not torch.allclose(states[3][0], states[-1][0], atol=1e-2)
    for bad in (7, -1, 2.5):
        with pytest.raises(ValueError, match=f"MiniLM layer {bad!r} does not exist; expected an integer from 0 to 6"):
            CommandEncoder("contextual", layer=bad)
    masker = Masker("transformer", "contextual", None, layer=3)
    save_masker(masker, tmp_path / "m", {})
    loaded, card = load_masker(tmp_path / "m")
    assert card["minilm_layer"] == 3 and loaded.encoder.layer == 3


def test_masker_trains_saves_and_loads_on_a_tiny_dataset(tmp_path):
    from lgm_lite.commands.build import build_dataset
    from lgm_lite.commands.dataset import load_split
    from lgm_lite.masker.model import MaskerError, load_masker
    from lgm_lite.masker.train import MaskerConfig, evaluate_masker, train_masker

    data = tmp_path / "data"
    build_dataset("stacks", data, seed=0, pairs=20, source="oracle", progress=False)
    summary = train_masker(data, tmp_path / "m", MaskerConfig(epochs=1, max_steps=3, batch=4, threads=1),
                           progress=False)  # fmt: skip
    assert summary["steps"] == 3 and len(summary["history"]) == 1
    epoch = summary["history"][0]  # training ends before the dev evaluation that the time cap also counts
    assert 0 < epoch["trained_seconds"] <= epoch["seconds"] <= summary["wall_seconds"] + 0.05
    masker, card = load_masker(tmp_path / "m")
    assert card["model"] == "transformer" and card["vocabulary"][:2] == ["<pad>", "<unk>"]
    metrics = evaluate_masker(masker, load_split(data, "test", augment=False))
    assert 0.0 <= metrics["block_accuracy"] <= 1.0 and metrics["ies"] >= 0.0
    (tmp_path / "m.safetensors").write_bytes(b"broken")
    with pytest.raises(MaskerError, match="corrupt"):
        load_masker(tmp_path / "m")


def test_training_batches_match_the_datasets_pooled_samples(tmp_path):
    import torch.nn.functional as F

    from lgm_lite.commands.build import build_dataset
    from lgm_lite.commands.dataset import load_split
    from lgm_lite.masker.data import TrainingSet

    data = tmp_path / "data"
    build_dataset("rows", data, seed=0, pairs=12, source="oracle", progress=False)
    split = load_split(data, "train")
    train = TrainingSet.from_command_datasets([split], 112)
    assert len(train) == len(split)
    generator = torch.Generator().manual_seed(0)
    for index in range(0, len(split), split.copies):  # every flip of every example, clean copy
        sample, batch = split[index], train.batch([index], generator)
        assert batch["command"][0] == sample["command"]
        assert torch.allclose(batch["input"][0], F.avg_pool2d(sample["input"][None], 2)[0], atol=1e-6)
        for key in ("grasp_mask", "place_mask", "grasp_state", "place_state"):
            assert torch.equal(batch[key][0], sample[key].long()), key
    noisy = train.batch([1], generator)["input"][0] - train.batch([0], generator)["input"][0]
    assert 0.015 < float(noisy.std()) < 0.035  # sigma 0.05 at 224 px is 0.025 after 2 x 2 pooling


def test_masker_names_the_expected_input_and_takes_other_shapes():
    from lgm_lite.masker.model import Masker

    vocab = Vocabulary.from_commands(["move the red block"])
    masker = Masker("transformer", "learned", vocab)
    with pytest.raises(ValueError, match=r"images have shape \(1, 3, 224, 224\); expected \(B, 4, 224, 224\)"):
        masker(torch.zeros(1, 3, 224, 224), ["move the red block"])
    state = Masker("transformer", "learned", vocab, shape={"image_size": 64, "in_channels": 21, "patch": 4,
                                                             "num_classes": 21})  # fmt: skip
    out = state.logits(torch.zeros(2, 21, 64, 64), ["move the red block"] * 2)
    assert out["grasp_mask"].shape == (2, 2, 16, 16) and out["place_state"].shape == (2, 21, 16, 16)
    with pytest.raises(ValueError, match="unknown network sizes"):
        Masker("unet", "learned", vocab, shape={"depth": 3})


def test_network_side_matches_the_built_network():
    from lgm_lite.masker.model import Masker, network_side

    vocab = Vocabulary.from_commands(["move the red block"])
    for model, config, shape in (("transformer", "cpu", None), ("transformer", "paper", None), ("unet", "cpu", None),
                                 ("transformer", "cpu", {"image_size": 64, "patch": 4})):  # fmt: skip
        assert network_side(model, config, shape) == Masker(model, "learned", vocab, config, shape).size
    with pytest.raises(ValueError, match="unknown model 'lstm'"):
        network_side("lstm", "cpu")


def test_relative_bias_plot_has_one_panel_per_head():
    from dataclasses import replace

    from lgm_lite.masker.plots import show_relative_bias

    model = TransformerMasker(replace(TINY, relative_bias=True))
    fig = show_relative_bias(model, "place", 0)
    assert len(fig.axes) == TINY.heads
    with pytest.raises(ValueError, match="no relative-offset bias"):
        show_relative_bias(TransformerMasker(replace(TINY, relative_bias=False)))


def test_written_out_biased_attention_equals_sdpa_with_its_gradients():
    from lgm_lite.masker.transformer import _biased_attention

    g = torch.Generator().manual_seed(0)
    q, k, v = (torch.randn(2, 4, 30, 16, generator=g, requires_grad=True) for _ in range(3))
    mask = torch.randn(1, 4, 30, 30, generator=g) + torch.zeros(2, 1, 1, 30).index_fill_(3, torch.arange(25, 30), -1e9)
    mask.requires_grad_()
    grads = []
    for attend in (_biased_attention, lambda *t: torch.nn.functional.scaled_dot_product_attention(*t[:3], t[3])):
        for t in (q, k, v, mask):
            t.grad = None
        out = attend(q, k, v, mask)
        out.pow(2).sum().backward()
        grads.append([out.detach(), *(t.grad.clone() for t in (q, k, v, mask))])
    for ours, sdpa in zip(*grads):
        torch.testing.assert_close(ours, sdpa, rtol=1e-5, atol=1e-6)


def test_dev_curves_draw_one_line_per_cell_with_a_history():
    from lgm_lite.bisk.plots import show_dev_curves

    history = [{"step": 10, "block_accuracy": 0.5, "ies": 2.0, "seconds": 60.0},
               {"step": 20, "block_accuracy": 0.8, "ies": 1.5, "seconds": 120.0}]  # fmt: skip
    cell = {"model": "transformer", "embed": "static", "input": "state", "patch": 4, "reconstruction": True}
    cells = [{**cell, "dev_history": history}, {**cell, "model": "unet", "dev_history": history}, dict(cell),
             {**cell, "recipe": "layer3", "seed": 1, "dev_history": history}]  # fmt: skip
    fig = show_dev_curves(cells, "Table 7")
    accuracy, ies = fig.axes[:2]
    assert len(accuracy.lines) == 3 and len(ies.lines) == 3  # the cell without a history is left out
    labels = [line.get_label() for line in accuracy.lines]
    assert labels[0] == "transformer static state k4 recon" and labels[2].endswith("recon layer3 seed 1")
    assert accuracy.lines[1].get_linestyle() == "--" and list(accuracy.lines[0].get_xdata()) == [1.0, 2.0]


def test_cooldown_takes_the_rate_linearly_to_zero_at_the_end_of_the_budget(tmp_path):
    from lgm_lite.commands.build import build_dataset
    from lgm_lite.masker.model import load_masker
    from lgm_lite.masker.train import MaskerConfig, cooldown_factor, train_masker

    assert cooldown_factor(0.5, 0.0) == 1.0 and cooldown_factor(1.0, 0.0) == 1.0, "share 0: the paper's schedule"
    assert cooldown_factor(0.6, 0.3) == 1.0 and cooldown_factor(1.0, 0.3) == 0.0
    assert cooldown_factor(0.85, 0.3) == pytest.approx(0.5) and cooldown_factor(1.2, 0.3) == 0.0
    data = tmp_path / "data"
    build_dataset("stacks", data, seed=0, pairs=12, source="oracle", progress=False)
    def trained(steps: int, share: float) -> dict:
        config = MaskerConfig(epochs=1, max_steps=steps, batch=4, threads=1, cooldown=share)
        out = tmp_path / f"m{steps}_{round(share * 100)}"  # no dot in the name: it would read as a suffix
        train_masker(data, out, config, progress=False)
        return load_masker(out)[0].state_dict()

    # two steps, the second in a cooldown of half the budget: its rate is 0, so only the first step counts
    one, cooled, two = trained(1, 0.0), trained(2, 0.5), trained(2, 0.0)
    assert all(torch.equal(one[k], cooled[k]) for k in one), "a zero rate must leave the weights alone"
    assert not all(torch.equal(one[k], two[k]) for k in one), "without the cooldown the second step trains"


def test_location_loss_makes_the_locations_compete_for_the_target():
    from lgm_lite.masker.transformer import location_loss

    positive = torch.zeros(1, 4, 4)
    positive[0, 1, 2] = 1.0
    on_target, elsewhere, flat = torch.zeros(3, 1, 2, 4, 4)
    on_target[0, 1, 1, 2] = 5.0
    elsewhere[0, 1, 3, 3] = 5.0
    assert location_loss(flat, positive).item() == pytest.approx(np.log(16)), "uniform odds: log of the locations"
    assert location_loss(on_target, positive) < location_loss(flat, positive) < location_loss(elsewhere, positive)
    # a confident second candidate costs the loss even when the target is just as confident;
    # the per-location loss of Eq. (2) would not see the difference
    both = on_target.clone()
    both[0, 1, 3, 3] = 5.0
    assert location_loss(both, positive) > location_loss(on_target, positive) + 0.5
    out = {f"{t}_mask": both for t in ("grasp", "place")}
    out.update({f"{t}_state": torch.zeros(1, 3, 4, 4) for t in ("grasp", "place")})
    targets = {f"{t}_mask": positive.long() for t in ("grasp", "place")}
    targets.update({f"{t}_state": torch.zeros(1, 4, 4, dtype=torch.long) for t in ("grasp", "place")})
    assert loss_eq2(out, targets, location_weight=1.0) > loss_eq2(out, targets) + 1.0


def test_the_offset_bias_kept_outside_autograd_is_the_one_gathered_afresh_and_follows_the_weights():
    from dataclasses import replace

    model = TransformerMasker(replace(TINY, relative_bias=True)).eval()
    torch.manual_seed(0)
    with torch.no_grad():
        for p in model.parameters():
            p.normal_(0.0, 0.1)
    images = torch.randn(2, TINY.in_channels, TINY.image_size, TINY.image_size)
    tokens = torch.randn(2, 5, TINY.embed_dim)
    padding = torch.tensor([[False] * 5, [False, False, False, True, True]])

    def outputs(grad: bool) -> dict:
        with torch.set_grad_enabled(grad):
            return {k: v.detach() for k, v in model(images, tokens, padding).items()}

    fresh, kept = outputs(True), outputs(False)
    assert all(torch.equal(fresh[k], kept[k]) for k in fresh)
    five = tokens, padding
    tokens, padding = torch.randn(2, 8, TINY.embed_dim), torch.zeros(2, 8, dtype=torch.bool)  # another length
    assert all(torch.equal(a, b) for a, b in zip(outputs(True).values(), outputs(False).values()))
    tokens, padding = five
    with torch.no_grad():  # an optimiser step or a state-dict load changes the table in place
        for name, p in model.named_parameters():
            if name.endswith("rel_bias"):
                p.add_(1.0)
    moved, fresh = outputs(False), outputs(True)
    assert all(torch.equal(moved[k], fresh[k]) for k in fresh)
    assert not torch.equal(moved["place_mask"], kept["place_mask"])
