"""Hostile and broken files on the command line (issue 12, item 6): a probe per class of bad input.

Specification, for every probe class:

* no Python traceback, ever: a refusal is one line ``quadsafe <command>: error: <file>: <key>:
  <problem>`` naming the file (or the option), the key and the problem, exit status 2, and
  shorter than MAX_MESSAGE_CHARS;
* bounded resources: an alias bomb, a deep nesting, a size that implies gigabytes is refused
  before anything large is built (the probes that would exhaust memory run in a subprocess
  with a 4 GiB address-space limit and a time limit, so that they fail instead of the machine);
* an unwritable or directory ``--out``/``--plot``/``--bag`` is refused before the work starts;
* a failed run leaves no output behind (and never deletes a file that was there before);
* ``bag info`` checks metadata.yaml against the MCAP files themselves.

The probe classes: OUTPUT (output paths of every writing command), JSON and YAML (the
loaders of PLAN.json, GAINS.json, scenarios, metadata.yaml), RANGES (physically absurd
values), BAG (corrupt MCAP files) and LEFTOVERS (failed runs). The loaders and the output
staging these rely on are specified in ``test_bounded_files.py``.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

import quadsafe_ros
from quadsafe_ros.bounds.uniform_bounds import uniform_bounds
from quadsafe_ros.cli import main
from quadsafe_ros.control.gains import ControlGains
from quadsafe_ros.files.gains_file import GainsFile, save_gains
from quadsafe_ros.files.plan_file import save_plan
from quadsafe_ros.files.scenario import load_scenario
from quadsafe_ros.planning.pipeline import plan_mission

ROOT = Path(quadsafe_ros.__file__).resolve().parent.parent  # the code under test (children run it too)
GOLDEN_BAG = ROOT / "tests" / "data" / "ros2_golden" / "bag_real_jazzy"
LAB_YAML = (ROOT / "quadsafe_ros" / "scenarios" / "lab.yaml").read_text()
SEED_YAML = (ROOT / "quadsafe_ros" / "scenarios" / "seed_5m.yaml").read_text()
MEMORY_LIMIT = 4 * 1024**3
MAX_MESSAGE_CHARS = 2000  # quadsafe_ros.errors.MAX_MESSAGE_CHARS (this file imports only what predates the probes)


# --------------------------------------------------------------------------------------------
# Running a command and judging its answer


@dataclass
class Answer:
    code: int | None
    out: str
    err: str

    @property
    def traceback(self) -> bool:
        return "Traceback (most recent call last)" in self.err


def run_in_process(argv: list[str], capsys: pytest.CaptureFixture[str]) -> Answer:
    """``quadsafe ARGV`` through the dispatcher; an exception that escapes it counts as a traceback."""
    capsys.readouterr()
    try:
        code: int | None = main(argv)
    except BaseException:
        code = None
        print(traceback.format_exc(), file=sys.stderr)
    got = capsys.readouterr()
    return Answer(code, got.out, got.err)


def _limit_memory() -> None:  # pragma: no cover - runs in the child
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def run_limited(argv: list[str], timeout: float = 90.0) -> Answer:
    """``python -m quadsafe_ros ARGV`` in a child with 4 GiB of address space and a time limit."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "quadsafe_ros", *argv],
            capture_output=True,
            text=True,
            timeout=timeout,
            preexec_fn=_limit_memory,
            env=env,
        )
    except subprocess.TimeoutExpired as exc:
        err = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else str(exc.stderr or "")
        return Answer(None, "", f"timed out after {timeout} s\n{err}")
    return Answer(proc.returncode, proc.stdout, proc.stderr)


def assert_refused(answer: Answer, *names: str, code: int = 2) -> None:
    """A clean refusal: no traceback, exit ``code``, one short message that names ``names``."""
    assert not answer.traceback, answer.err[-3000:]
    assert answer.code == code, f"exit {answer.code}:\n{answer.err[-3000:]}"
    assert len(answer.err) < MAX_MESSAGE_CHARS + 200, f"{len(answer.err)} characters of error"
    for name in names:
        assert name in answer.err, f"{name!r} not in: {answer.err[-1500:]}"


def tree(folder: Path) -> set[str]:
    """Every path under ``folder`` (relative), hidden ones included."""
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


# --------------------------------------------------------------------------------------------
# Fixtures: good inputs (the probes alter one thing at a time)


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("good")
    sc = load_scenario("seed_5m")
    b = uniform_bounds(sc.vehicle, ControlGains(0.05, 0.03, 0.005, 0.001), 0.5468, 0.6124, sc.limits, sc.initial_set)
    gains = save_gains(folder / "GAINS.json", GainsFile(b, "given", None, None))
    plan = save_plan(folder / "PLAN.json", plan_mission(sc, GainsFile(b, "given", None, None)))
    bag = folder / "bag"
    shutil.copytree(GOLDEN_BAG, bag)
    return {"gains": gains, "plan": plan, "bag": bag}


def _scenario(tmp_path: Path, text: str, name: str = "probe.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _with(base: str, section: str, value: object) -> str:
    """The scenario ``base`` with one section replaced."""
    doc = yaml.safe_load(base)
    doc[section] = value
    return yaml.safe_dump(doc)


def billion_laughs(levels: int = 9) -> str:
    """A YAML flow list of anchors, each a list of nine aliases of the previous one: 9^levels nodes."""
    parts = ["&a0 [x, x, x, x, x, x, x, x, x]"]
    parts += [f"&a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]" for k in range(1, levels)]
    return "[" + ", ".join(parts) + "]"


# --------------------------------------------------------------------------------------------
# OUTPUT: every output option of every writing command, given a path that cannot be written


Build = Callable[[dict[str, Path], Path, Path], list[str]]


def _output_cases() -> list[tuple[str, Build, str, str]]:
    """(id, argv builder(good inputs, bad path, a writable folder), option, kind of bad path)."""

    def tune(g: dict[str, Path], x: Path, ok: Path) -> list[str]:
        return ["tune", "seed_5m", "--out", str(x)]

    def plan_out(g: dict[str, Path], x: Path, ok: Path) -> list[str]:
        return ["plan", "seed_5m", "--gains", str(g["gains"]), "--out", str(x)]

    def plan_plot(g: dict[str, Path], x: Path, ok: Path) -> list[str]:
        return [*plan_out(g, ok / "ok.json", ok), "--plot", str(x)]

    def certify_out(g: dict[str, Path], x: Path, ok: Path) -> list[str]:
        return ["certify", str(g["plan"]), "--runs", "1", "--t-final", "0.2", "--no-progress", "--out", str(x)]

    def certify_plot(g: dict[str, Path], x: Path, ok: Path) -> list[str]:
        return [*certify_out(g, ok / "ok.json", ok), "--plot", str(x)]

    def report(g: dict[str, Path], x: Path, ok: Path) -> list[str]:
        return ["report", str(g["bag"]), "--out", str(x)]

    def demo(g: dict[str, Path], x: Path, ok: Path) -> list[str]:
        return ["demo", "seed_5m", "--no-sil", "--runs", "1", "--out", str(x)]

    def sil_bag(g: dict[str, Path], x: Path, ok: Path) -> list[str]:
        return ["sil", "seed_5m", "--bag", str(x)]

    def sil_logs(g: dict[str, Path], x: Path, ok: Path) -> list[str]:
        return ["sil", "seed_5m", "--bag", str(ok / "newbag"), "--log-dir", str(x)]

    def bag_record(g: dict[str, Path], x: Path, ok: Path) -> list[str]:
        return ["bag", "record", "-a", "--duration", "0.1", "-o", str(x)]

    files = [("tune", tune, "--out"), ("plan", plan_out, "--out"), ("certify", certify_out, "--out")]
    folders = [
        ("certify-plot", certify_plot, "--plot"),
        ("report", report, "--out"),
        ("demo", demo, "--out"),
        ("sil-logs", sil_logs, "--log-dir"),
    ]
    cases = []
    for name, build, option in files:
        cases += [(f"{name}-directory", build, option, "directory"), (f"{name}-under-a-file", build, option, "under")]
    cases += [
        ("plan-plot-directory", plan_plot, "--plot", "directory"),
        ("plan-plot-under-a-file", plan_plot, "--plot", "under"),
        ("plan-plot-no-format", plan_plot, "--plot", "no_suffix"),
    ]
    for name, build, option in folders:
        cases += [(f"{name}-a-file", build, option, "file"), (f"{name}-under-a-file", build, option, "under")]
    cases += [
        ("sil-bag-under-a-file", sil_bag, "--bag", "under"),
        ("bag-record-under-a-file", bag_record, "--output", "under"),
    ]
    return cases


@pytest.mark.parametrize(
    ("build", "option", "kind"), [c[1:] for c in _output_cases()], ids=[c[0] for c in _output_cases()]
)
def test_output_an_unwritable_path_is_refused_before_the_work(
    build: Build,
    option: str,
    kind: str,
    good: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    blocker = tmp_path / "blocker"
    if kind == "directory":
        blocker.mkdir()
        (blocker / "keep.txt").write_text("mine")
        bad = blocker
    elif kind == "file":
        blocker.write_text("mine")
        bad = blocker
    elif kind == "under":
        blocker.write_text("mine")
        bad = blocker / "sub" / "out.json"
    else:  # a figure without a format
        bad = tmp_path / "figure"
    before = tree(tmp_path)
    answer = run_in_process(build(good, bad, tmp_path), capsys)
    assert_refused(answer, option, str(bad) if kind != "under" else str(blocker))
    assert tree(tmp_path) == before, "the refused run created files"
    if blocker.is_file():
        assert blocker.read_text() == "mine"
    elif blocker.is_dir():
        assert (blocker / "keep.txt").read_text() == "mine"


def test_output_figure_of_an_unknown_format_is_refused(
    good: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["plan", "seed_5m", "--gains", str(good["gains"]), "--out", str(tmp_path / "p.json")]
    answer = run_in_process([*argv, "--plot", str(tmp_path / "plan.xyz")], capsys)
    assert_refused(answer, "--plot", "plan.xyz", "not a figure format")
    assert tree(tmp_path) == set()


# --------------------------------------------------------------------------------------------
# JSON: PLAN.json and GAINS.json, read by verify, certify and plan


def _json_cases() -> list[tuple[str, bytes | None]]:
    deep = b"[" * 100_000 + b"]" * 100_000
    return [
        ("not-utf8", b'{"format": "quadsafe-plan", "name": "\xff\xfe"}'),
        ("deep-nesting", deep),
        ("deep-nesting-under-the-limit-of-python", b'{"a": ' + b"[" * 900 + b"]" * 900 + b"}"),
        ("huge-integer", b'{"version": ' + b"9" * 5000 + b"}"),
        ("nan", b'{"format": "quadsafe-plan", "version": 1, "margin": NaN}'),
        ("empty", b""),
        ("a-directory", None),
    ]


def _json_file(tmp_path: Path, content: bytes | None) -> Path:
    path = tmp_path / "doc.json"
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    return path


@pytest.mark.parametrize("content", [c for _, c in _json_cases()], ids=[i for i, _ in _json_cases()])
@pytest.mark.parametrize("loader", ["verify-plan", "certify-plan", "plan-gains"])
def test_json_a_broken_file_is_refused_naming_it(
    loader: str,
    content: bytes | None,
    good: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    bad = _json_file(tmp_path, content)
    out = tmp_path / "out.json"
    argv = {
        "verify-plan": ["verify", str(bad)],
        "certify-plan": ["certify", str(bad), "--runs", "1", "--out", str(out)],
        "plan-gains": ["plan", "seed_5m", "--gains", str(bad), "--out", str(out)],
    }[loader]
    answer = run_in_process(argv, capsys)
    assert_refused(answer, str(bad))
    assert not out.exists()


def test_json_a_file_over_the_size_limit_is_not_read(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "PLAN.json"
    with bad.open("wb") as fh:  # sparse: 1 GiB on paper, nothing on disk
        fh.truncate(1024**3)
    assert_refused(run_in_process(["verify", str(bad)], capsys), str(bad), "larger than the limit")


def test_json_a_plan_lasting_ages_is_refused(good: dict[str, Path], tmp_path: Path, capsys) -> None:
    # What `trajectory: {T0: 1e300}` used to produce: a "verified" plan with T = 8.5e299 s.
    doc = json.loads(good["plan"].read_text())
    doc["trajectory"]["durations"] = [d * 1e297 for d in doc["trajectory"]["durations"]]
    doc["duration"] = sum(doc["trajectory"]["durations"])
    bad = tmp_path / "LONG.json"
    bad.write_text(json.dumps(doc))
    assert_refused(run_in_process(["verify", str(bad)], capsys), str(bad), "trajectory.durations", "limit")


# --------------------------------------------------------------------------------------------
# YAML: scenarios (tune, plan) and bag metadata


def _yaml_cases() -> list[tuple[str, Callable[[], bytes], str]]:
    """(id, content, text the refusal must contain)."""
    return [
        ("not-utf8", lambda: LAB_YAML.replace("name: lab", "name: l\xe4b").encode("latin-1"), "not UTF-8"),
        ("deep-nesting", lambda: ("name: " + "[" * 50_000 + "]" * 50_000 + "\n").encode(), "nested deeper"),
        ("deep-mapping", lambda: ("name: " + "{a: " * 20_000 + "1" + "}" * 20_000 + "\n").encode(), "nested deeper"),
        (
            "huge-integer",
            lambda: LAB_YAML.replace("max_vertices: 400", "max_vertices: " + "9" * 5000).encode(),
            "digits",
        ),
        ("invalid-date", lambda: LAB_YAML.replace("name: lab", "name: 2024-02-30").encode(), "line 9"),
        ("recursive-alias", lambda: LAB_YAML.replace("name: lab", "name: &r [*r]").encode(), "recursive"),
        (
            "long-value",
            lambda: LAB_YAML.replace("name: lab", "name: [" + "x" * 600_000 + "]").encode(),
            "more characters",
        ),
    ]


@pytest.mark.parametrize(("make", "says"), [c[1:] for c in _yaml_cases()], ids=[c[0] for c in _yaml_cases()])
@pytest.mark.parametrize("command", ["tune", "plan"])
def test_yaml_a_broken_scenario_is_refused_naming_it(
    command: str,
    make: Callable[[], bytes],
    says: str,
    good: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    bad = tmp_path / "probe.yaml"
    bad.write_bytes(make())
    out = tmp_path / "out.json"
    argv = {"tune": ["tune", str(bad), "--out", str(out)], "plan": ["plan", str(bad), "--out", str(out)]}[command]
    answer = run_in_process([*argv, "--gains", str(good["gains"])] if command == "plan" else argv, capsys)
    assert_refused(answer, str(bad), says)
    assert not out.exists()


@pytest.mark.parametrize("where", ["name", "unknown-key", "obstacles"])
def test_yaml_an_alias_bomb_is_refused_at_once(where: str, good: dict[str, Path], tmp_path: Path) -> None:
    # 2 KB that expand to 9^9 = 387 million nodes: once a MemoryError after 83 s, or a 157 MB message.
    bomb = billion_laughs()
    text = {
        "name": LAB_YAML.replace("name: lab", f"name: {bomb}"),
        "unknown-key": LAB_YAML + f"\nlaughs: {bomb}\n",
        "obstacles": LAB_YAML.replace("obstacles:\n", f"obstacles: {bomb}\nignored:\n"),
    }[where]
    bad = _scenario(tmp_path, text)
    assert len(text) < len(LAB_YAML) + 2048
    answer = run_limited(["plan", str(bad), "--gains", str(good["gains"]), "--out", str(tmp_path / "p.json")])
    assert_refused(answer, str(bad), "expands to more than")


def test_yaml_an_alias_bomb_in_a_bags_metadata_is_refused(good: dict[str, Path], tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(good["bag"], bag)
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    assert "ros_distro: jazzy" in text
    meta.write_text(text.replace("ros_distro: jazzy", f"ros_distro: {billion_laughs()}"))
    assert_refused(run_limited(["bag", "info", str(bag)]), "metadata.yaml", "expands to more than")


def test_yaml_sharing_under_the_limit_still_loads(tmp_path: Path) -> None:
    # Anchors and aliases are ordinary YAML: a scenario that reuses a box loads as before.
    text = LAB_YAML.replace(
        "obstacles:\n  - {lower: [-0.2, -0.2, 0.0], upper: [0.0, 0.0, 1.5]}",
        "obstacles:\n  - &pillar {lower: [-0.2, -0.2, 0.0], upper: [0.0, 0.0, 1.5]}\n  - *pillar",
    )
    sc = load_scenario(_scenario(tmp_path, text))
    assert len(sc.obstacles) == 2 and sc.obstacles[0] == sc.obstacles[1]


# --------------------------------------------------------------------------------------------
# RANGES: values no quadrotor has, refused with the key before anything is allocated


RANGE_CASES = [
    ("v_max-1e12", "limits", {"v_max": [1e12, 1e12, 1e12], "a_max": [0.1, 0.1, 9.9]}, "limits.v_max"),
    ("a_max-1e12", "limits", {"v_max": [1, 1, 1], "a_max": [1e12, 1e12, 1e12]}, "limits.a_max"),
    ("T0-1e-300", "trajectory", {"control_points": 15, "T0": 1e-300, "alpha_T": 1.1}, "trajectory.T0"),
    ("T0-1e300", "trajectory", {"control_points": 15, "T0": 1e300, "alpha_T": 1.1}, "trajectory.T0"),
    ("alpha_T-1e300", "trajectory", {"control_points": 15, "T0": 100, "alpha_T": 1e300}, "trajectory.alpha_T"),
    ("control_points-1e6", "trajectory", {"control_points": 10**6, "T0": 100, "alpha_T": 1.1}, "control_points"),
    ("control_points-1e4", "trajectory", {"control_points": 10**4, "T0": 100, "alpha_T": 1.1}, "control_points"),
    (
        "max_vertices-1e9",
        "planner",
        {"alpha": 0.9, "max_vertices": 10**9, "c_sample": 0.9, "seed": 0},
        "planner.max_vertices",
    ),
    ("domain-1e300", "domain", {"lower": [-1e300, -1e300, -1e300], "upper": [1e300, 1e300, 1e300]}, "domain.lower"),
    # 10 001 boxes, one written out and aliased (the YAML stays small; the planner would not).
    ("obstacles-10001", "obstacles", "&o {lower: [1, 1, 0], upper: [1.1, 1.1, 0.1]}", "obstacles"),
]


@pytest.mark.parametrize(("section", "value", "key"), [c[1:] for c in RANGE_CASES], ids=[c[0] for c in RANGE_CASES])
def test_ranges_an_absurd_size_is_refused_with_its_key(
    section: str, value: object, key: str, good: dict[str, Path], tmp_path: Path
) -> None:
    if isinstance(value, str):  # one box written out, then aliased: the YAML stays small
        doc = yaml.safe_load(SEED_YAML)
        del doc[section]
        text = yaml.safe_dump(doc) + f"{section}: [{value}" + ", *o" * 10_000 + "]\n"
    else:
        text = _with(SEED_YAML, section, value)
    bad = _scenario(tmp_path, text)
    out = tmp_path / "p.json"
    answer = run_limited(["plan", str(bad), "--gains", str(good["gains"]), "--out", str(out)])
    assert_refused(answer, str(bad), key)
    assert not out.exists()


def test_ranges_a_tube_too_large_for_memory_is_refused_before_building_its_lp(tmp_path: Path) -> None:
    # 2000 segments x 15 points: the dense junction maps alone would be ~ 20 GB.
    code = (
        "import numpy as np\n"
        "from quadsafe_ros.errors import ParameterError\n"
        "from quadsafe_ros.planning.bezier_lp import BezierLP, DerivativeBounds\n"
        "t = np.arange(2001) * 0.1\n"
        "w = np.stack([t, 0 * t, 0 * t + 1], axis=1)\n"
        "b = DerivativeBounds((0.7, 0.7, 0.7), (-0.1, -0.1, -0.3), (0.1, 0.1, 0.09))\n"
        "try:\n"
        "    BezierLP(w, np.full_like(w, 0.3), b, 15)\n"
        "except ParameterError as exc:\n"
        "    print(exc)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=90, preexec_fn=_limit_memory, env=env
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "trajectory.control_points" in proc.stdout and "GiB" in proc.stdout


# --------------------------------------------------------------------------------------------
# BAG: bag info and report on MCAP files that are not what metadata.yaml says


def _bag_copy(good: dict[str, Path], tmp_path: Path) -> tuple[Path, Path]:
    bag = tmp_path / "bag"
    shutil.copytree(good["bag"], bag)
    return bag, next(bag.glob("*.mcap"))


def test_bag_info_of_a_good_bag_agrees(good: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    answer = run_in_process(["bag", "info", str(good["bag"])], capsys)
    assert answer.code == 0 and "disagrees" not in answer.err
    assert "Messages:          402" in answer.out


@pytest.mark.parametrize("damage", ["random-bytes", "truncated", "empty", "missing"])
@pytest.mark.parametrize("command", ["info", "report"])
def test_bag_a_corrupt_mcap_file_is_refused(
    command: str, damage: str, good: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag, mcap = _bag_copy(good, tmp_path)
    data = mcap.read_bytes()
    if damage == "random-bytes":
        mcap.write_bytes(os.urandom(len(data)))
    elif damage == "truncated":
        mcap.write_bytes(data[: len(data) // 2])
    elif damage == "empty":
        mcap.write_bytes(b"")
    else:
        mcap.unlink()
    argv = ["bag", "info", str(bag)] if command == "info" else ["report", str(bag), "--out", str(tmp_path / "r")]
    answer = run_in_process(argv, capsys)
    assert_refused(answer, str(bag))
    assert not (tmp_path / "r").exists()


def test_bag_info_says_when_metadata_disagrees_with_the_mcap_file(
    good: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag, _ = _bag_copy(good, tmp_path)
    meta = bag / "metadata.yaml"
    doc = yaml.safe_load(meta.read_text())
    info = doc["rosbag2_bagfile_information"]
    info["message_count"] += 1000
    info["topics_with_message_count"][0]["message_count"] += 1000
    meta.write_text(yaml.safe_dump(doc, sort_keys=False))
    answer = run_in_process(["bag", "info", str(bag)], capsys)
    assert not answer.traceback and answer.code == 1
    assert "disagrees" in answer.err and "1402" in answer.err and "402" in answer.err
    topic = info["topics_with_message_count"][0]["topic_metadata"]["name"]
    assert topic in answer.err


# --------------------------------------------------------------------------------------------
# LEFTOVERS: a run that fails leaves nothing that looks like a result


def test_leftovers_a_plan_that_fails_verification_is_not_written(
    good: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from quadsafe_ros.planning import verifier

    real = verifier.verify_plan

    def failing(plan, scenario=None):  # type: ignore[no-untyped-def]
        report = real(plan, scenario)
        bad = verifier.Claim("probe", False, "a claim that fails")
        return verifier.VerificationReport([*report.claims, bad])

    monkeypatch.setattr(verifier, "verify_plan", failing)
    out, png = tmp_path / "plan.json", tmp_path / "plan.png"
    argv = ["plan", "seed_5m", "--gains", str(good["gains"]), "--out", str(out), "--plot", str(png)]
    answer = run_in_process(argv, capsys)
    assert not answer.traceback and answer.code == 1
    assert "not written" in answer.out
    assert tree(tmp_path) == set()


@pytest.mark.parametrize("failure", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_leftovers_a_certificate_whose_figures_fail_leaves_nothing_and_keeps_the_old_file(
    failure: BaseException,
    good: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from quadsafe_ros.plots import certificate_plots

    def broken(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise failure

    monkeypatch.setattr(certificate_plots, "save_certificate_plots", broken)
    cert = tmp_path / "cert.json"
    cert.write_text('{"an": "earlier certificate"}')
    argv = ["certify", str(good["plan"]), "--runs", "1", "--t-final", "0.2", "--no-progress"]
    answer = run_in_process([*argv, "--out", str(cert), "--plot", str(tmp_path / "figs" / "certificate")], capsys)
    assert not answer.traceback, answer.err
    assert answer.code in (2, 130)
    assert tree(tmp_path) == {"cert.json"}
    assert cert.read_text() == '{"an": "earlier certificate"}'


def test_leftovers_a_demo_that_fails_at_once_creates_no_folder(tmp_path: Path, capsys) -> None:
    bad = _scenario(tmp_path, _with(LAB_YAML, "tuning", {"gain_lower": -1}))
    out = tmp_path / "new" / "demo"
    answer = run_in_process(["demo", str(bad), "--no-sil", "--out", str(out)], capsys)
    assert not answer.traceback and answer.code == 2
    assert "tuning.gain_lower" in answer.out + answer.err
    assert tree(tmp_path) == {"probe.yaml"}
