"""lgm_lite.run_folders: a run folder is never wiped or mixed with another without a word (issue 27, point 1)."""

import pytest

from lgm_lite.run_folders import RunFolderError, check_outputs, prepare_run_folder, shown

MARKER = "checkpoint/state.json"
OWNED = ("checkpoint", "log.csv")


def _run(folder):
    """A folder holding a committed run: its marker, a log, and a file that is not the verb's."""
    (folder / "checkpoint").mkdir(parents=True)
    (folder / MARKER).write_text("{}")
    (folder / "checkpoint" / "model_0000007.safetensors").write_bytes(b"x")
    (folder / "log.csv").write_text("a\n1\n")
    (folder / "notes.txt").write_text("mine")
    return folder


def _refused(excinfo, *needles):
    message = str(excinfo.value)
    assert "\n" not in message and all(n in message for n in needles), message


def test_a_new_or_empty_folder_starts_a_run(tmp_path):
    new = tmp_path / "a" / "b"
    assert prepare_run_folder(new, resume=False, force=False, marker=MARKER) == new and new.is_dir()
    assert prepare_run_folder(new, resume=False, force=False, marker=MARKER) == new  # still empty: fine


def test_a_folder_holding_anything_is_refused_without_resume_or_force(tmp_path):
    run = _run(tmp_path / "run")
    with pytest.raises(RunFolderError) as excinfo:
        prepare_run_folder(run, resume=False, force=False, marker=MARKER, owned=OWNED)
    _refused(excinfo, f"run folder {run} already holds a run; expected --resume to continue it or --force to start "
                      "afresh")  # fmt: skip
    assert (run / MARKER).is_file() and (run / "log.csv").read_text() == "a\n1\n"  # nothing touched
    (other := tmp_path / "other").mkdir()
    (other / "x").write_text("")
    with pytest.raises(RunFolderError, match="is not empty \\(it holds no run"):  # not called a run
        prepare_run_folder(other, resume=False, force=False, marker=MARKER)


def test_force_removes_the_marker_and_the_verbs_files_only(tmp_path):
    run = _run(tmp_path / "run")
    prepare_run_folder(run, resume=False, force=True, marker=MARKER, owned=OWNED)
    assert sorted(p.name for p in run.iterdir()) == ["notes.txt"]


def test_force_removes_the_marker_even_when_owned_does_not_name_it(tmp_path):
    run = _run(tmp_path / "run")
    prepare_run_folder(run, resume=False, force=True, marker=MARKER, owned=())
    assert not (run / MARKER).exists() and (run / "log.csv").exists()  # never resumable as the old run


def test_resume_needs_the_marker(tmp_path):
    run = _run(tmp_path / "run")
    assert prepare_run_folder(run, resume=True, force=False, marker=MARKER) == run
    (run / MARKER).unlink()
    with pytest.raises(RunFolderError) as excinfo:
        prepare_run_folder(run, resume=True, force=False, marker=MARKER)
    _refused(excinfo, str(run), "holds no checkpoint (checkpoint/state.json)", "nothing to resume")
    with pytest.raises(RunFolderError) as excinfo:
        prepare_run_folder(tmp_path / "nowhere", resume=True, force=False, marker=MARKER)
    _refused(excinfo, "does not exist", "nothing to resume")
    assert not (tmp_path / "nowhere").exists()


def test_resume_and_force_together_are_refused_before_anything_is_removed(tmp_path):
    run = _run(tmp_path / "run")
    with pytest.raises(RunFolderError) as excinfo:
        prepare_run_folder(run, resume=True, force=True, marker=MARKER, owned=OWNED)
    _refused(excinfo, "--resume and --force", "expected one")
    assert (run / MARKER).is_file()


@pytest.mark.parametrize("resume, force", [(False, False), (False, True), (True, False)])
def test_a_file_is_refused(tmp_path, resume, force):
    path = tmp_path / "file.txt"
    path.write_text("keep me")
    with pytest.raises(RunFolderError) as excinfo:
        prepare_run_folder(path, resume=resume, force=force, marker=MARKER, owned=("file.txt",))
    _refused(excinfo, f"run folder {path} is a file; expected a folder")
    assert path.read_text() == "keep me"


def test_a_folder_that_cannot_be_made_is_one_line(tmp_path):
    (tmp_path / "file.txt").write_text("")
    with pytest.raises(RunFolderError) as excinfo:
        prepare_run_folder(tmp_path / "file.txt" / "run", resume=False, force=False, marker=MARKER)
    _refused(excinfo, "cannot use run folder", "expected a folder path that can be written")
    with pytest.raises(RunFolderError) as excinfo:
        prepare_run_folder(tmp_path / "a\0b", resume=False, force=False, marker=MARKER)
    _refused(excinfo, "cannot use run folder")
    with pytest.raises(RunFolderError) as excinfo:  # not the current folder
        prepare_run_folder("", resume=False, force=True, marker=MARKER)
    _refused(excinfo, "run folder '' is empty")


def test_long_paths_are_shortened_in_messages(tmp_path):
    path = tmp_path / ("x" * 150) / ("y" * 150)
    path.parent.mkdir()
    path.write_text("")
    with pytest.raises(RunFolderError) as excinfo:
        prepare_run_folder(path, resume=False, force=False, marker=MARKER)
    assert len(str(excinfo.value)) < 200 and "..." in str(excinfo.value)
    assert shown("short") == "short" and len(shown("y" * 500)) <= 80


# -- folders of named checkpoints: masker table1/table3/efficiency, bisk train/grid ----------------------------------
def test_check_outputs_refuses_a_checkpoint_an_earlier_run_left_unless_force(tmp_path):
    (tmp_path / "unet_rows.safetensors").write_bytes(b"x")
    (tmp_path / "other.safetensors").write_bytes(b"y")
    names = ["unet_rows.safetensors", "transformer_rows.safetensors"]
    with pytest.raises(RunFolderError) as excinfo:
        check_outputs(tmp_path, names, force=False)
    _refused(excinfo, "--out", "unet_rows.safetensors", "--force")
    assert check_outputs(tmp_path, names, force=True) == tmp_path  # --force: the runs replace it
    assert check_outputs(tmp_path, ["transformer_rows.safetensors"], force=False) == tmp_path  # other names: fine
    assert (tmp_path / "unet_rows.safetensors").read_bytes() == b"x"  # nothing removed or made by the check
    new = tmp_path / "new" / "folder"
    assert check_outputs(new, names, force=False) == new and not new.exists()


def test_check_outputs_refuses_a_file_and_a_path_under_one(tmp_path):
    (tmp_path / "f").write_text("a file")
    for path, needle in ((tmp_path / "f", "is a file"), (tmp_path / "f" / "sub", "cannot be made")):
        with pytest.raises(RunFolderError) as excinfo:
            check_outputs(path, [], force=True)
        _refused(excinfo, needle)
    with pytest.raises(RunFolderError) as excinfo:
        check_outputs("a\0b", [], force=False)
    _refused(excinfo, "cannot use --out")
    with pytest.raises(RunFolderError) as excinfo:
        check_outputs(" ", [], force=True)
    _refused(excinfo, "--out ' ' is empty")
