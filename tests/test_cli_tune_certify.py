"""Specification of ``quadsafe tune`` and ``quadsafe certify`` (run in-process through the dispatcher)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from quadsafe_ros.cli import main
from quadsafe_ros.files.gains_file import load_gains
from quadsafe_ros.model.vehicle import CRAZYFLIE_21
from quadsafe_ros.parameters import LoopParams, to_dict


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("cli")


@pytest.fixture(scope="module")
def gains_path(workdir):
    path = workdir / "GAINS.json"
    assert main(["tune", "seed_5m", "--out", str(path)]) == 0
    return path


@pytest.fixture(scope="module")
def plan_path(workdir, gains_path):
    path = workdir / "PLAN.json"
    assert main(["plan", "seed_5m", "--gains", str(gains_path), "--out", str(path), "--no-verify"]) == 0
    return path


def test_tune_writes_a_verified_gains_file_and_one_line(workdir, capsys):
    out = workdir / "G1.json"
    assert main(["tune", "seed_5m", "--out", str(out), "--method", "dual_annealing", "--seed", "4"]) == 0
    line = capsys.readouterr().out.strip()
    assert "\n" not in line and "L_p=" in line and "dual_annealing (seed 4)" in line
    doc = json.loads(out.read_text())
    assert doc["method"] == "dual_annealing" and doc["seed"] == 4 and doc["wall_time_s"] > 0
    for key in ("c1", "c2", "V2_bar", "L_p", "L_v", "L_f", "L_u", "beta", "alpha_0", "alpha_1", "alpha_2", "gamma1"):
        assert key in doc
    assert doc["L_p"] <= 0.2589  # beats the seed (thesis 5.1.2)
    assert load_gains(out, CRAZYFLIE_21).bounds.L_p == doc["L_p"]


def test_tune_bad_scenario_exits_2_naming_the_key(workdir, capsys):
    bad = workdir / "bad.yaml"
    bad.write_text(
        "domain: {lower: [0, 0, 0], upper: [5, 5, 5]}\nstart: [0.5, 0.5, 1.0]\n"
        "target: {lower: [4, 4, 4], upper: [5, 5, 5]}\nobstacles: []\ntuning: {gain_lower: -1}\n"
    )
    assert main(["tune", str(bad), "--out", str(workdir / "never.json")]) == 2
    err = capsys.readouterr().err
    assert "tuning.gain_lower" in err
    assert not (workdir / "never.json").exists()


def test_certify_a_plan_writes_cert_and_plots(workdir, gains_path, plan_path, capsys):
    cert = workdir / "CERT.json"
    plots = workdir / "plots"
    rc = main(
        [
            "certify",
            str(plan_path),
            "--gains",
            str(gains_path),
            "--runs",
            "3",
            "--seed",
            "2",
            "--out",
            str(cert),
            "--t-final",
            "3",
            "--ideal",
            "--plot",
            str(plots),
            "--plot-points",
            "20000",
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0, out
    assert out.splitlines()[0].startswith("CERTIFIED: 3/3 runs")
    doc = json.loads(cert.read_text())
    assert doc["certified"] is True and doc["runs"] == 3 and doc["settings"]["seed"] == 2
    assert doc["margin"] >= doc["bounds"]["L_p"]
    assert doc["loop"] is None and list(doc["checks"]) == ["e_p", "e_v", "f", "V2", "V"]
    for name in ("fig_5_4_initial_points.png", "fig_5_7_initial_set.png", "fig_5_8_errors.png"):
        png = plots / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_certify_flies_the_loop_of_the_plans_scenario_by_default(workdir, plan_path, capsys):
    cert = workdir / "CERT_LOOP.json"
    rc = main(["certify", str(plan_path), "--runs", "2", "--t-final", "2", "--out", str(cert), "--workers", "2"])
    out = capsys.readouterr().out
    doc = json.loads(cert.read_text())
    assert rc == (0 if doc["certified"] else 1), out
    # the seed_5m scenario declares no loop: the defaults, a Crazyflie lab (onboard, 100 Hz, 20 ms, gyro)
    assert doc["loop"] == to_dict(LoopParams())
    assert list(doc["checks"]) == ["e_p", "e_v", "f", "p(t)"]
    line = out.splitlines()[0]
    assert "onboard 100 Hz, 20 ms, 0.5 mm + 2 mrad, gyro rates" in line
    assert "worst observed/bound: e_p " in line and "conservatism bound/worst: e_p " in line
    assert doc["conservatism"]["e_p"] == pytest.approx(1.0 / doc["worst_ratio"]["e_p"])
    # the tuned gains, flown onboard, stay well inside the thesis's L_p
    assert doc["worst_ratio"]["e_p"] < 1.0 and doc["violations"]["e_p"] == 0


def test_certify_refuses_gains_the_plan_was_not_made_for(workdir, plan_path, capsys):
    other = workdir / "other.json"
    assert main(["tune", "seed_5m", "--out", str(other), "--method", "simulated_annealing"]) == 0
    capsys.readouterr()
    rc = main(["certify", str(plan_path), "--gains", str(other), "--runs", "1", "--out", str(workdir / "c.json")])
    assert rc == 2
    assert "not the gains" in capsys.readouterr().err


def test_certify_exits_1_when_the_certificate_fails(workdir, plan_path, capsys):
    # The same path flown 20 times faster: |g e3 + p_dd| far beyond a_max, so (4.34) fails.
    doc = json.loads(Path(plan_path).read_text())
    doc["trajectory"]["durations"] = [d / 20.0 for d in doc["trajectory"]["durations"]]
    doc["duration"] = sum(doc["trajectory"]["durations"])
    fast = workdir / "FAST.json"
    fast.write_text(json.dumps(doc))
    cert = workdir / "CERT_FAST.json"
    rc = main(["certify", str(fast), "--runs", "2", "--out", str(cert), "--t-final", "0.5"])
    out = capsys.readouterr().out
    assert rc == 1, out
    assert out.startswith("NOT CERTIFIED")
    result = json.loads(cert.read_text())
    assert result["certified"] is False
    assert any("(4.34)" in r for r in result["reasons"])
