"""The ``quadsafe`` command: one entry point for users without ROS.

Each subcommand lives in its own module of this package and provides
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only
when their command runs, so ``quadsafe node ...`` does not pay for cvxpy.

Exit status 2 with one line ``quadsafe <command>: error: <file>: <key>: <problem>`` (cut to
MAX_MESSAGE_CHARS) for every refused input; an output that cannot be written is refused
before the work starts (:mod:`quadsafe_ros.files.outputs`), and a failed run leaves no output.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from quadsafe_ros.errors import MAX_MESSAGE_CHARS, QuadsafeError, shorten

# name -> (module, one-line help). The order is the order of ``quadsafe --help``.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("quadsafe_ros.cli.demo", "the seed's mission end to end: tune, plan, verify, fly in software-in-the-loop"),
    "tune": ("quadsafe_ros.cli.tune", "autotune the gains for a scenario (4.63) and write GAINS.json"),
    "plan": ("quadsafe_ros.cli.plan", "synthesise the safe tube and Bezier trajectory, write PLAN.json"),
    "verify": ("quadsafe_ros.cli.verify", "re-check every claim of a plan against its scenario"),
    "certify": ("quadsafe_ros.cli.certify", "Monte Carlo certificate of the tracking bounds along a plan"),
    # sil_fleet: the sil command with --roster (several vehicles), else cli/sil.py's one vehicle
    "sil": ("quadsafe_ros.cli.sil_fleet", "fly a scenario (or a roster's vehicles) with the node suite over DDS"),
    "node": ("quadsafe_ros.cli.node", "run one node (planner, sim, controller, monitor, mocap_bridge) without ROS"),
    "bag": ("quadsafe_ros.cli.bag", "record or inspect rosbag2 (MCAP) bags over DDS"),
    "report": ("quadsafe_ros.cli.report", "draw the flight and error-vs-bound figures from a bag"),
    "go": ("quadsafe_ros.cli.operator", "the operator's go: arm and fly the verified plan (a READY controller)"),
    "abort": ("quadsafe_ros.cli.operator", "the operator's abort: hover where it is, then land straight down"),
    "emergency": ("quadsafe_ros.cli.operator", "the operator's emergency: motors off, latched"),
}


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="quadsafe", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_module, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] not in COMMANDS:
        parser = _build_parser()
        if args and args[0] not in ("-h", "--help"):
            parser.print_usage(sys.stderr)
            print(f"quadsafe: unknown command {args[0]!r}", file=sys.stderr)
            return 2
        parser.print_help()
        return 0 if args else 2
    name = args[0]
    module = importlib.import_module(COMMANDS[name][0])
    sub = argparse.ArgumentParser(prog=f"quadsafe {name}", description=COMMANDS[name][1])
    module.add_arguments(sub)
    sub.set_defaults(command_name=name)  # one module may serve several commands (go, abort, emergency)
    ns = sub.parse_args(args[1:])
    try:
        return int(module.run(ns))
    except QuadsafeError as exc:
        print(f"quadsafe {name}: error: {shorten(str(exc), MAX_MESSAGE_CHARS)}", file=sys.stderr)
        return 2
    except OSError as exc:  # the file system refused (every output is checked first; this is a race or a full disk)
        where = exc.filename if exc.filename is not None else "(file system)"
        print(f"quadsafe {name}: error: {where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"quadsafe {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
