"""``quadsafe plan`` and ``quadsafe verify``: files written, claims printed, clear refusals."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from scenario_files import write_open_room

from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.cli import main
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.files.gains_file import GainsFile, save_gains
from quadsafe_ros.files.plan_file import load_plan
from quadsafe_ros.files.scenario import load_scenario


@pytest.fixture(scope="module")
def gains_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    sc = load_scenario("seed_5m")
    b = uniform_bounds(sc.vehicle, ControlGains(0.05, 0.03, 0.005, 0.001), 0.5468, 0.6124, sc.limits, sc.initial_set)
    return save_gains(tmp_path_factory.mktemp("gains") / "GAINS.json", GainsFile(b, "given", None, None))


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory, gains_path: Path) -> tuple[Path, Path, str]:
    out = tmp_path_factory.mktemp("plan")
    plan, png = out / "PLAN.json", out / "plan.png"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "quadsafe_ros",
            "plan",
            "seed_5m",
            "--gains",
            str(gains_path),
            "--out",
            str(plan),
            "--plot",
            str(png),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    return plan, png, proc.stdout


def test_plan_writes_a_plan_and_a_figure(planned: tuple[Path, Path, str]) -> None:
    plan_path, png, stdout = planned
    plan = load_plan(plan_path)
    assert plan.n_boxes >= 2 and plan.n_segments == plan.n_boxes - 1
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert "T growth rule" in stdout and "shorter search" in stdout
    assert f"{plan.n_boxes} boxes" in stdout
    assert "claims hold" in stdout  # plan re-checks what it wrote


def test_verify_prints_every_claim_and_passes(
    planned: tuple[Path, Path, str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["verify", str(planned[0])]) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.startswith(("PASS", "FAIL"))]
    assert len(lines) > 15 and all(ln.startswith("PASS") for ln in lines)
    assert "margin >= L_p" in out


def test_verify_fails_a_tampered_plan(planned: tuple[Path, Path, str], tmp_path: Path, capsys) -> None:
    doc = json.loads(planned[0].read_text())
    box = doc["tube"][2]
    doc["trajectory"]["control_points"][2][7][1] = box["center"][1] + box["radius"][1] + 0.1
    bad = tmp_path / "BAD.json"
    bad.write_text(json.dumps(doc))
    assert main(["verify", str(bad)]) == 1
    out = capsys.readouterr().out
    assert "FAIL  trajectory: control points of segment i in box i-1: segment 3 outside box 2" in out
    assert "FAILED" in out


def test_verify_against_a_changed_scenario_file(planned: tuple[Path, Path, str], tmp_path: Path, capsys) -> None:
    plan = load_plan(planned[0])
    doc = dict(plan.scenario)
    c = plan.tube_centers[3].tolist()
    doc["obstacles"] = [*doc["obstacles"], {"lower": [x - 0.05 for x in c], "upper": [x + 0.05 for x in c]}]
    path = tmp_path / "changed.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert main(["verify", str(planned[0]), "--scenario", str(path), "-q"]) == 1
    out = capsys.readouterr().out
    assert "FAIL  tube: boxes avoid the inflated obstacles" in out
    assert "PASS" not in out  # -q prints only failures


def _write_scenario(tmp_path: Path, **changes: Any) -> Path:
    return write_open_room(tmp_path / "scenario.yaml", **changes)


def test_no_safe_tube_exits_nonzero_with_the_closest_approach(tmp_path: Path, gains_path: Path, capsys) -> None:
    wall = [{"lower": [1.9, 0, 0], "upper": [2.1, 4, 4]}]  # separates the start from the target
    path = _write_scenario(tmp_path, obstacles=wall)
    rc = main(["plan", str(path), "--gains", str(gains_path), "--out", str(tmp_path / "P.json")])
    err = capsys.readouterr().err
    assert rc == 2
    assert "no safe tube" in err and "closest approach" in err
    assert not (tmp_path / "P.json").exists()


def test_infeasible_limits_exit_nonzero_naming_the_cause(tmp_path: Path, gains_path: Path, capsys) -> None:
    path = _write_scenario(tmp_path, limits={"v_max": [0.1, 0.1, 0.1], "a_max": [0.1, 0.1, 9.9]})
    rc = main(["plan", str(path), "--gains", str(gains_path), "--out", str(tmp_path / "P.json")])
    err = capsys.readouterr().err
    assert rc == 2
    assert "limits.v_max" in err and "L_v" in err


def test_gains_for_another_problem_are_refused(tmp_path: Path, gains_path: Path, capsys) -> None:
    path = _write_scenario(tmp_path, limits={"v_max": [1, 1, 1], "a_max": [0.2, 0.2, 9.9]})
    rc = main(["plan", str(path), "--gains", str(gains_path), "--out", str(tmp_path / "P.json")])
    assert rc == 2
    assert "a_max" in capsys.readouterr().err


def test_plan_without_gains_tunes_first(tmp_path: Path, capsys) -> None:
    out = tmp_path / "PLAN.json"
    assert main(["plan", "lab", "--out", str(out), "--no-time-search"]) == 0
    stdout = capsys.readouterr().out
    assert "tuning" in stdout and "L_p" in stdout
    plan = load_plan(out)
    assert plan.T_search is None and plan.timing["tune_s"] > 0
    assert plan.margin == pytest.approx(plan.gains["L_p"])


def test_missing_files_are_reported(tmp_path: Path, capsys) -> None:
    assert main(["plan", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "P.json")]) == 2
    assert "nope.yaml" in capsys.readouterr().err
    assert main(["verify", str(tmp_path / "nope.json")]) == 2
    assert "cannot read the plan" in capsys.readouterr().err


def test_a_shipped_scenario_is_named_portably_and_found_on_another_machine(
    planned: tuple[Path, Path, str], tmp_path: Path, capsys
) -> None:
    """A plan of a shipped scenario names it ``seed_5m``, not this install's absolute path, so a
    colleague's ``quadsafe verify`` finds the file; a plan written by an older version with
    another machine's install path still resolves to the shipped file (its content is checked)."""
    doc = json.loads(planned[0].read_text())
    assert doc["scenario"]["source"] == "seed_5m"
    assert main(["verify", str(planned[0]), "-q"]) == 0
    doc["scenario"]["source"] = "/home/someone/.venv/lib/python3.12/site-packages/quadsafe_ros/scenarios/seed_5m.yaml"
    moved = tmp_path / "PLAN.json"
    moved.write_text(json.dumps(doc))
    assert main(["verify", str(moved), "-q"]) == 0
    capsys.readouterr()
    user = tmp_path / "mine.yaml"
    user.write_text("x: 1\n")
    from quadsafe_ros.files.scenario import portable_source

    assert portable_source(str(user)) == str(user)  # any other file: as given
