"""The bounded readers and the output staging behind the hostile-input probes (``test_hostile_inputs.py``).

:mod:`quadsafe_ros.files.bounded`: YAML alias expansion counted on the node graph before
anything is built, nesting and integer sizes limited, JSON likewise; :mod:`quadsafe_ros.errors`:
messages that quote a huge value are cut; :mod:`quadsafe_ros.files.outputs`: outputs staged and
committed only on success, a user's other files kept.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml

from quadsafe_ros.errors import MAX_PROBLEM_CHARS, FileError, ParameterError, QuadsafeError
from quadsafe_ros.files.atomic import write_json_atomic
from quadsafe_ros.files.bounded import MAX_DEPTH, BoundedLoader, compose_yaml, load_json, load_yaml
from quadsafe_ros.files.outputs import OutputPathError, RunOutputs, check_output_file, check_output_folder
from quadsafe_ros.files.scenario import ScenarioError, scenario_from_mapping

ROOT = Path(__file__).resolve().parent.parent
LAB_YAML = (ROOT / "quadsafe_ros" / "scenarios" / "lab.yaml").read_text()


def billion_laughs(levels: int = 9) -> str:
    """A YAML flow list of anchors, each a list of nine aliases of the previous one: 9^levels nodes."""
    parts = ["&a0 [x, x, x, x, x, x, x, x, x]"]
    parts += [f"&a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]" for k in range(1, levels)]
    return "[" + ", ".join(parts) + "]"


def test_bounded_yaml_counts_aliases_before_building() -> None:
    with pytest.raises(FileError, match="expands to more than"):
        load_yaml(f"x: {billion_laughs(7)}\n", "bomb.yaml")  # 9^7 = 4.8 million nodes
    doc = load_yaml(f"x: {billion_laughs(5)}\n", "ok.yaml")  # 9^5 = 59 049 nodes: fine
    assert len(doc["x"]) == 5

    class Small(BoundedLoader):
        max_nodes = 100

    with pytest.raises(FileError, match="more than 100 nodes"):
        load_yaml("[" + "1, " * 200 + "1]", "many.yaml", Small)
    with pytest.raises(FileError, match="recursive alias"):
        compose_yaml("a: &a [*a]\n", "loop.yaml")
    with pytest.raises(FileError, match=f"nested deeper than {MAX_DEPTH}"):
        load_yaml("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1), "deep.yaml")
    assert load_yaml("[" * MAX_DEPTH + "]" * MAX_DEPTH, "ok.yaml") is not None


def test_bounded_json_refuses_nesting_and_long_integers(tmp_path: Path) -> None:
    path = tmp_path / "doc.json"
    path.write_text("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1))
    with pytest.raises(FileError, match="nested deeper"):
        load_json(path)
    path.write_text("[" * MAX_DEPTH + "]" * MAX_DEPTH)
    assert load_json(path) == load_json(path)
    path.write_text('{"n": ' + "1" * 101 + "}")
    with pytest.raises(FileError, match="digits"):
        load_json(path)
    path.write_text('{"a": 1,\n "b": }')
    with pytest.raises(FileError, match=r"doc\.json: line 2, column 7: not valid JSON"):
        load_json(path)


def test_messages_quoting_a_huge_value_are_cut() -> None:
    exc = ParameterError("name", f"must be a string, got {list(range(100_000))!r}")
    assert len(exc.problem) <= MAX_PROBLEM_CHARS and "more characters" in exc.problem
    doc = yaml.safe_load(LAB_YAML)
    doc["name"] = list(range(100_000))
    with pytest.raises(ScenarioError) as info:
        scenario_from_mapping(doc, "big.yaml")
    assert str(info.value).startswith("big.yaml: name: must be a non-empty string")
    assert len(str(info.value)) < MAX_PROBLEM_CHARS + 200


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_written_json_is_readable_like_any_new_file_and_write_errors_are_named(tmp_path: Path) -> None:
    path = write_json_atomic(tmp_path / "PLAN.json", {"a": 1})
    assert path.stat().st_mode & 0o777 == 0o666 & ~_umask()  # not tempfile's 0600
    (tmp_path / "folder").mkdir()
    with pytest.raises(QuadsafeError, match=r"folder: cannot write \(Is a directory\)"):
        write_json_atomic(tmp_path / "folder", {"a": 1})
    with pytest.raises(ValueError):  # NaN: refused before anything is created
        write_json_atomic(tmp_path / "new" / "x.json", {"a": float("nan")})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["PLAN.json", "folder"]


def test_output_paths_are_checked_naming_the_option(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("mine")
    (tmp_path / "dir").mkdir()
    cases = [
        (lambda: check_output_file(tmp_path / "dir", "--out"), "is a directory"),
        (lambda: check_output_file(tmp_path / "file" / "x.json", "--out"), "is a file, not a folder"),
        (lambda: check_output_file("/dev/null", "--out"), "not a regular file"),
        (lambda: check_output_file(tmp_path / "plot", "--plot", figure=True), "no suffix is not a figure format"),
        (lambda: check_output_folder(tmp_path / "file", "--plot"), "is a file, not a folder"),
        (lambda: check_output_folder(tmp_path / "dir", "--bag", must_not_exist=True), "already exists"),
    ]
    for check, says in cases:
        with pytest.raises(OutputPathError, match=says) as info:
            check()
        assert info.value.field in ("--out", "--plot", "--bag")
    assert check_output_file(tmp_path / "a" / "b" / "PLAN.json", "--out") == tmp_path / "a" / "b" / "PLAN.json"
    assert check_output_file(tmp_path / "fig.PNG", "--plot", figure=True).name == "fig.PNG"
    assert not (tmp_path / "a").exists()


def test_committed_outputs_keep_the_users_other_files_and_a_failed_run_leaves_nothing(tmp_path: Path) -> None:
    folder = tmp_path / "figs"
    folder.mkdir()
    (folder / "mine.txt").write_text("mine")
    (folder / "a.png").write_text("old")
    with RunOutputs() as outputs:
        staged = outputs.folder(folder, "--plot")
        (staged / "a.png").write_text("new")
        (staged / "b.png").write_text("new")
        plan = outputs.file(tmp_path / "deep" / "er" / "PLAN.json", "--out")
        plan.write_text("{}")
        outputs.commit()
    assert {p.name: p.read_text() for p in folder.iterdir()} == {"mine.txt": "mine", "a.png": "new", "b.png": "new"}
    assert (tmp_path / "deep" / "er" / "PLAN.json").read_text() == "{}"
    assert not [p for p in tmp_path.rglob(".*")], "a staged name is left"
    with RunOutputs() as outputs:
        outputs.file(tmp_path / "new" / "x" / "PLAN.json", "--out").write_text("{}")
        outputs.folder(folder, "--plot")
    assert not (tmp_path / "new").exists() and (folder / "mine.txt").exists()
