"""``quadsafe demo``: the pipeline a newcomer runs first, composed of the real commands."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from quadsafe_ros.cli import main


def test_demo_without_sil_tunes_plans_verifies_and_certifies(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "lab", "--out", str(out), "--runs", "3", "--no-sil"]) == 0
    text = capsys.readouterr().out
    assert "all 4 steps passed" in text
    gains = json.loads((out / "gains.json").read_text())
    plan = json.loads((out / "plan.json").read_text())
    cert = json.loads((out / "cert.json").read_text())
    # The plan was made with the tuned gains' certified bound as its margin, and certified.
    assert plan["margin"] >= gains["L_p"] - 1e-12
    assert cert["certified"] is True
    assert (out / "plan.png").stat().st_size > 0


def test_demo_refuses_a_non_empty_output_without_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    out.mkdir()
    (out / "keep.txt").write_text("user data")
    assert main(["demo", "lab", "--out", str(out), "--no-sil"]) == 2
    assert "--out" in capsys.readouterr().err
    assert (out / "keep.txt").exists()
