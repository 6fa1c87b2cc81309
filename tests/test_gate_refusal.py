"""Noise larger than the initial set leaves the arming gate no room: tune, plan and certify refuse it (G8, G9).

Each refusal exits 2 before any tuning output, planning or simulation is written, and names the
limiting loop quantity and the largest value that would work (docs/loop_bounds.md section 12).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from scenario_files import write_open_room

from quadsafe_ros.bounds.robust_gate import largest_gate_noise
from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.cli import main
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.files.gains_file import GainsFile, save_gains
from quadsafe_ros.files.scenario import load_scenario

SEED_GAINS = ControlGains(0.05, 0.03, 0.005, 0.001)


def _scenario(tmp_path: Path, name: str, **loop: float) -> Path:
    return write_open_room(tmp_path / name, loop=loop)


def _gains(tmp_path: Path, scenario: Path) -> Path:
    sc = load_scenario(str(scenario))
    b = uniform_bounds(sc.vehicle, SEED_GAINS, 0.5468, 0.6124, sc.limits, sc.initial_set)
    return save_gains(tmp_path / "GAINS.json", GainsFile(b, "given", None, None))


def _largest_in(err: str, quantity: str) -> float:
    m = re.search(rf"loop\.{quantity}: [0-9.e-]+ \w+ exceeds the largest ([0-9.e-]+) ", err)
    assert m, err
    return float(m.group(1))


def test_tune_refuses_position_noise_beyond_the_initial_set_naming_the_largest(tmp_path: Path, capsys) -> None:
    path = _scenario(tmp_path, "noisy.yaml", position_noise=0.005)
    out = tmp_path / "GAINS.json"
    assert main(["tune", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert 0.001 < _largest_in(err, "position_noise") < 0.002 and "(4.62)" in err
    assert not out.exists()


def test_plan_refuses_it_before_planning_and_certify_before_flying(tmp_path: Path, capsys) -> None:
    quiet = _scenario(tmp_path, "quiet.yaml")  # the lab's loop: 0.5 mm + 2 mrad
    gains = _gains(tmp_path, quiet)
    noisy = _scenario(tmp_path, "noisy.yaml", attitude_noise=0.02)
    plan = tmp_path / "PLAN.json"
    assert main(["plan", str(noisy), "--gains", str(gains), "--out", str(plan), "--no-time-search"]) == 2
    err = capsys.readouterr().err
    sc = load_scenario(str(noisy))
    b = uniform_bounds(sc.vehicle, SEED_GAINS, 0.5468, 0.6124, sc.limits, sc.initial_set)
    expected = largest_gate_noise(b, sc.loop, "attitude_noise")
    assert _largest_in(err, "attitude_noise") == pytest.approx(expected, rel=1e-3)
    assert not plan.exists()
    # a plan made for the quiet loop, certified against the noisy one
    assert main(["plan", str(quiet), "--gains", str(gains), "--out", str(plan), "--no-time-search"]) == 0
    capsys.readouterr()
    cert = tmp_path / "CERT.json"
    rc = main(["certify", str(plan), "--scenario", str(noisy), "--runs", "1", "--out", str(cert)])
    assert rc == 2
    assert _largest_in(capsys.readouterr().err, "attitude_noise") == pytest.approx(expected, rel=1e-3)
    assert not cert.exists()
