# ruff: noqa: E501
"""Writes ``09_free_form_commands.ipynb`` (outputs cleared): ``python notebooks/make_09_free_form_commands.py``."""

from pathlib import Path

from _make import write

CELLS = [
    ("md", """# 09 · Commands in your own words

The paper's title promises *natural-language* instructions, but its commands are two templates (§4.1): *"stack the red block on the blue block"* and *"move the red block next to the blue block"*. A person writes *"put the red one on top of the blue block"*, *"Red beside blue!"* or *"stak the red blok on the blue block"*. This notebook makes the whole chain take such commands:

1. a seeded **grammar of paraphrases** for every recorded pair, with a **held-out split** of surface forms (the language counterpart of Table 3's colour-pair folds);
2. **side words** (*"to the left of the blue block"*) that the image flips of §4.1 remap;
3. maskers trained on the **mixed language** with MiniLM's pretrained contextual features, so unseen words and typos land near known ones;
4. a **command reader** that tells the task, the block to move and its target, or refuses in one line;
5. the benchmarks, templates against seen against held-out paraphrases."""),
    ("code", """import json

import numpy as np
import torch
from IPython.display import Markdown, display

import lgm_lite
from lgm_lite.commands.augment import flip_command
from lgm_lite.commands.build import ensure_dataset
from lgm_lite.commands.dataset import load_split
from lgm_lite.commands.directions import VARIANTS
from lgm_lite.commands.language import LanguageDataset
from lgm_lite.commands.paraphrase import TYPO_RATE, compose, paraphrase, render
from lgm_lite.guide import language_plots as lp
from lgm_lite.guide.agent import GuidedAgent, load_policies
from lgm_lite.guide.commands import GuideError
from lgm_lite.guide.maskers import NetworkMasks, masker_checkpoint
from lgm_lite.guide.reader import default_reader
from lgm_lite.guide.widgets import GuidePanel
from lgm_lite.masker.model import load_masker
from lgm_lite.tables import language_markdown
from lgm_lite.world import BlockWorld

LEVEL = lgm_lite.run_level()
torch.set_num_threads(1)
print(f"run level {LEVEL}; typo rate {TYPO_RATE:.0%} of words of three or more letters")"""),
    ("md", """## 1 · The grammar

A paraphrase is a set of choices, one per slot: a **frame** (word order), verbs, nouns, a relation, fillers before and after, a case and a punctuation mark. Each slot's forms are tagged *seen* (used in training) or *held out* (never in training). A **held-out** command takes at least one slot from a held-out pool, so it can never occur in training; a **seen** one takes every slot from the seen pools."""),
    ("code", """display(Markdown(lp.grammar_markdown()))"""),
    ("md", """Case (lower, Sentence, Title, UPPER) and punctuation (none, `.`, `!`, `...`) are drawn for every paraphrase and never held out. Then each word of three or more letters gets one **typo** with probability {TYPO_RATE}: a letter deleted, doubled, swapped with its neighbour, or replaced by a neighbouring key on a QWERTY keyboard. Everything is drawn from a generator seeded by integers (a seed, the example's uid, a copy number), so the same key gives the same command byte for byte.

Here are the languages for one recorded pair (the fourth, **side**, is below):"""),
    ("code", """display(Markdown(lp.examples_markdown("stacks", "red", "blue")))
assert paraphrase("stacks", "red", "blue", "heldout", (0, 3)) == paraphrase("stacks", "red", "blue", "heldout", (0, 3))"""),
    ("md", """The recorded datasets keep their template commands, so Tables 1-3 still mean what the paper means; the paraphrases are drawn on the fly (`lgm_lite/commands/language.py`). For training, each example is seen under four commands (`TRAINING_MIX`): the template, two seen paraphrases and a side command, where a row place lies on a clear side of *b* (else a third paraphrase). The masker starts from the template model of Table 1 (`--init`): it already knows where blocks are and where places go, and only what reads the words starts fresh."""),
    ("md", """## 2 · Side words, and what the flips do to them

*"Next to the blue block"* names no side: for a lone blue block every side is right, which is why the rows IES stays high (notebook 04's row-sides analysis). A **side command** names one. Sides are read in the top-down **image**, as a person looking at it would: *left* is towards column 0 (world −x), *right* towards the last column (+x), *above* towards row 0 (world +y), *below* towards the last row (−y). A recorded place gets a side when the direction from *b* to the placed block lies within 30° of an axis.

§4.1 flips every training image across four axes and "manipulates the command accordingly": a horizontal flip turns *left* into *right*, the transpose turns *left* into *above*. The table shows one side command under the identity and the four flips."""),
    ("code", """ph = compose("rows", "red", "blue", "side", np.random.default_rng(5), side=(0, -1), typos=False)
rows = [f"| {flip} | {render(ph, flip)} | {flip_command(render(ph), flip) == render(ph, flip)} |" for flip in VARIANTS]
display(Markdown("| flip | command | flip of the text agrees |\\n|---|---|---|\\n" + "\\n".join(rows)))"""),
    ("md", """## 3 · Where a pretrained encoder puts words it never saw

The maskers and the reader take their word features from all-MiniLM-L6-v2, a pretrained sentence encoder shipped in a PyPI package (no download). Held-out words and typos were never in training, but MiniLM places them near words that were. Below: the nearest seen relation phrases of held-out ones and of typos, by cosine similarity in MiniLM's sentence space (each phrase embedded alone)."""),
    ("code", """seen = ["on", "onto", "on top of", "over", "on to", "next to", "beside", "by", "near", "adjacent to"]
queries = ["atop", "upon", "alongside", "close to", "ontop of", "nxet to", "besdie", "neer"]
lines = ["| unseen | nearest seen phrases (cosine) |", "|---|---|"]
lines += [f"| {q} | " + ", ".join(f"{w} ({s})" for w, s in nn) + " |" for q, nn in lp.nearest_neighbours(queries, seen)]
display(Markdown("\\n".join(lines)))"""),
    ("code", """lp.relation_map_figure();"""),
    ("md", """Stacking relations and row relations fall on two sides of the picture, and the held-out ones (ringed) fall with their task. That is what lets the reader's task head, trained on seen phrases only, read *"atop"* as a stack."""),
    ("md", """## 4 · The reader: task, block, target, or a refusal

`CommandReader` (`lgm_lite/guide/reader.py`) has three parts:

* **colours**: each word matched to the eight colour names with rapidfuzz's edit-distance ratio, so *"gren"* and *"bleu"* count, and grammar words (*"grab"*, *"cube"*) do not;
* **roles** (learned): a linear head on MiniLM's layer-3 state of each colour word says which block moves; a softmax over the named colours;
* **task** (learned): a linear head on two short phrases, each embedded alone, says stack, row or *something else*: the *relation*, the words just before the second block (*"on top of"*, *"next to"*), and the *action*, the words before the first colour (*"put"*, *"pick up"*, *"paint"*). The action is what tells *"hide the red block behind the blue one"* from a row. The command and both phrases go through MiniLM in one pass, laid end to end, each attending only to itself.

Both heads train in a few minutes on one core, on seen paraphrases and a small grammar of other requests. A command is refused, in one line saying what could not be told, when it names no colour or one, more than two or the same twice, when the task head is unsure or reads *something else*, when the role head is unsure, or when a colour is not in the scene. Nothing moves."""),
    ("code", """reader = default_reader()
for command in ["Stack the red block on the blue block.", "put the red one on top of the blue block", "red on blue",
                "stak the red blok on the blue block", "onto the green block, place the yellow one",
                "Slide the purple cube alongside the gren one, please!",
                "move the red block to the left of the blue block"]:
    print(f"{command!r:58} -> {reader.read(command).describe()}")"""),
    ("code", """for command in ["make me a sandwich", "stack it", "put the red block somewhere", "stack the red block on the red block",
                "paint the red block green", "put the red block on the blue or the green one"]:
    try:
        reader.read(command)
    except GuideError as exc:
        print(exc)"""),
    ("md", """`tests/data/unexecutable_commands.json` holds 50 commands that cannot be carried out (nonsense, missing colours, colours not in the scene, ambiguous references, other tasks); `python -m lgm_lite reader refusals --json` gives each to the guided agent and checks that it refuses and that no block moves. Its result, and the speed of understanding a new command, from the results files:"""),
    ("code", """from lgm_lite.provenance import RESULTS_DIR

for name in ("language_refusals", "language_bench"):
    path = RESULTS_DIR / f"{name}.json"
    if path.is_file():
        m = json.loads(path.read_text())["metrics"]
        print(name, {k: v for k, v in m.items() if k not in ("per_command", "masker")})
    else:
        print(f"{path} is not there yet: `python -m lgm_lite reader {name.split('_')[1]} --results {path}` writes it")"""),
    ("md", """## 5 · One command, many phrasings: the masks

The shipped Transformer masker was trained on the mixed language. For one test image, its grasp and place masks under the template, a seen paraphrase, a held-out paraphrase and a side command for the same pair. The grasp should not change; the place moves only where the side word says where."""),
    ("code", """path, shipped = masker_checkpoint("transformer")
masker, card = load_masker(path)
print("masker:", path, "| language:", card.get("language", "template"), "| embeddings:", card.get("embed"))
quick = LEVEL == "quick"  # a tiny oracle recording; otherwise the default build (SPOT-Q's, cached after the first run)
rows_dir = ensure_dataset("rows", seed=0, pairs=16 if quick else None, source="oracle" if quick else None)
test = load_split(rows_dir, "test", augment=False)
side_view = LanguageDataset(test, "side")
base = side_view.rows[0] if len(side_view) else 0
sample = test[base]
a, b = sample["command"].split()[2], sample["command"].split()[-2]
commands = [sample["command"], paraphrase("rows", a, b, "seen", (1, 1)), paraphrase("rows", a, b, "heldout", (1, 2))]
if len(side_view):
    commands.append(side_view.commands[0])
lp.paraphrase_masks_figure(masker, sample, commands);"""),
    ("md", """## 6 · The benchmarks

`masker eval --language L` scores block accuracy and IES on the test pairs with every command drawn from language *L*; `guide --language L` runs Table 2's protocol with each step's command drawn from *L* (a refused command is re-worded and costs a turn). The table reads the results files (`data/results/language_*.json`); each records its command, seed, commit and wall time."""),
    ("code", """display(Markdown(language_markdown()))"""),
    ("md", """## 7 · The panel, in your own words

Type any command into the text box: the line under it shows what the reader understood (task, block, target and how sure it is), or why it cannot carry it out, before anything moves. A command that names another block than the one in the gripper makes the arm put its block back."""),
    ("code", """policies = load_policies()
panel_world = BlockWorld(seed=2026, num_blocks=8)
panel = GuidePanel(GuidedAgent(panel_world, policies, NetworkMasks(masker)), task="stacks", seed=2026)
colours = panel_world.colors
panel.text.value = f"Put the {colours[1]} one on top of the {colours[0]} block, please"
print(panel.understood.value)
panel.widget()"""),
    ("code", """steps = panel.run()
print(panel.message)
panel.text.value = "make me a sandwich"
print(panel.understood.value)
panel_world.close()"""),
    ("md", """## What next

* Hold out other forms (edit the pools in `lgm_lite/commands/paraphrase.py`) and retrain: `python -m lgm_lite masker train --language mixed --embed contextual ...` and `python -m lgm_lite reader train ...`.
* Write commands of your own into the panel, and see where the reader and the masks break.
* The Bisk et al. instructions (notebook 07) are free-form language written by people: the same MiniLM features carry the masker there."""),
]


if __name__ == "__main__":
    write(CELLS, Path(__file__).with_name("09_free_form_commands.ipynb"))
