"""The command reader's rule-based refusals (``guide/reader_rules.py``) and its English-word check on colours."""

from __future__ import annotations

import pytest

from lgm_lite.guide.commands import GuideError, read_in_scene
from lgm_lite.guide.reader import CommandRefused, default_reader, find_colours, words_of
from lgm_lite.guide.reader_rules import negation, question, repeated_colour, uncoloured_block, unknown_colour_words


@pytest.mark.parametrize("command, word", [
    ("please do not set the brown cube on the gray cube", "not"), ("You shouldn't stack purple on orange", "shouldn't"),
    ("never ever put the blue one next to the red one", "never"), ("dont move yellow beside green", "dont"),
    ("stack the red block on any block except the blue block", "except"),
    ("put green somewhere other than beside red", "other than"), ("yellow on red instead of on blue", "instead of"),
])  # fmt: skip
def test_a_negation_is_found_and_refused_before_anything_moves(command, word):
    assert negation(words_of(command)) == word
    with pytest.raises(CommandRefused, match=f"it says {word!r}"):
        default_reader().read(command)


@pytest.mark.parametrize("command", [
    "Where does the orange block go?", "did the gray one end up on the brown one", "when is red going on blue?",
    "Which block is beside green?",
    "ok so are you stacking purple on red?", "Should I place the blue block next to the yellow block?",
    "what happens if the red block goes on the green block",
])  # fmt: skip
def test_a_question_about_the_blocks_is_refused(command):
    assert question(words_of(command), command) is not None
    with pytest.raises(CommandRefused, match="asks a question"):
        default_reader().read(command)


@pytest.mark.parametrize("command", [
    "can you stack the purple block on the brown block?", "Could you please put orange next to gray?",
    "would you set the green one on the yellow one", "do you mind placing blue beside red",
    "how about the brown block on the orange block?", "do put the yellow block on the red block",
    "red on green?", "is", "when you are done, put the gray block on the purple block",
    "once it is clear, set orange beside brown.",
])  # fmt: skip
def test_a_request_framed_as_a_question_is_no_question(command):
    assert question(words_of(command), command) is None


def test_polite_questions_are_carried_out():
    r = default_reader().read("Can you stack the purple block on the brown block?")
    assert (r.task, r.a, r.b) == ("stacks", "purple", "brown")


def test_a_block_named_by_no_colour_is_refused():
    assert uncoloured_block(words_of("set a cube beside the green one")) == "a cube"
    assert uncoloured_block(words_of("put the orange brick by the gray brick")) is None
    assert uncoloured_block(words_of("stack the blocks: orange on gray")) is None  # the plural names no one block
    with pytest.raises(CommandRefused, match="names a block by no colour \\('the box'\\)"):
        default_reader().read("stack the box beside the purple one on the yellow one")


def test_a_colour_named_again_is_refused_as_more_than_one_move():
    assert repeated_colour(["gray", "brown", "brown"]) == "brown" and repeated_colour(["gray", "brown"]) is None
    with pytest.raises(CommandRefused, match="names the orange block more than once"):
        default_reader().read("stack purple on orange, then orange on purple")
    with pytest.raises(CommandRefused, match="names the green block twice"):
        default_reader().read("put the gren block onto the green block")


@pytest.mark.parametrize("word", ["row", "end", "been", "hello", "arrange", "corner", "fellow", "tray", "even"])
def test_english_words_are_not_misspelt_colours(word):
    found = find_colours(words_of(f"{word} the blue block and the red block"))
    assert [m.colour for m in found] == ["blue", "red"], word  # no mention gained from the word


@pytest.mark.parametrize("word, colour", [("blu", "blue"), ("purpl", "purple"), ("yelloe", "yellow"),
                                          ("oragne", "orange"), ("grren", "green")])  # fmt: skip
def test_misspelt_and_cut_short_colours_are_still_found(word, colour):
    assert [m.colour for m in find_colours(words_of(f"take the {word} cube"))] == [colour]


def test_a_word_in_a_colour_s_place_is_named():
    words = words_of("stack the silver block on the red one")
    assert unknown_colour_words(words, [m.index for m in find_colours(words)], frozenset()) == ["silver"]
    assert unknown_colour_words(words_of("put the other block on the big one"), [], frozenset()) == []
    with pytest.raises(CommandRefused, match="'teal' is not a block colour \\(expected red, blue"):
        default_reader().read("put the teal cube next to the orange cube")


@pytest.mark.parametrize("command, needle", [(42, "is a int, not text"), (b"red on blue", "is a bytes, not text"),
                                             ("red on blue \udcff", "is not valid text")])  # fmt: skip
def test_what_is_not_text_is_refused_in_one_line(command, needle):
    with pytest.raises(CommandRefused, match=needle) as info:
        default_reader().read(command)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("scene, needle", [
    (None, "not a list of colour names"), ("red,blue", "not a list"), ([], "not a list"),
    (["red", "teal"], "colour 'teal' is unknown"),
])  # fmt: skip
def test_a_scene_that_is_not_a_list_of_colours_is_one_line(scene, needle):
    with pytest.raises(GuideError, match=needle):
        read_in_scene("stack the red block on the blue block", scene)
