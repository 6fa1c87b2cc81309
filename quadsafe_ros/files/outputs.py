"""The files and folders one command writes: checked first, staged, renamed into place on success.

A command (``quadsafe plan``, ``certify``, ``report``...) declares its outputs before it works:

    with RunOutputs() as outputs:
        plan_path = outputs.file(args.out, "--out")          # checked now, before planning
        figure = outputs.file(args.plot, "--plot", figure=True)
        ...                                                # write to plan_path and figure
        outputs.commit()                                   # only when the run succeeded

* **Checked before any work** (:func:`check_output_file`, :func:`check_output_folder`): a
  directory where a file goes, a file where a folder goes, a path under a regular file, a
  device, a folder without write permission, a figure name whose format matplotlib does not
  know: a :class:`OutputPathError` naming the option, the path and the problem, exit status 2,
  before a 20-minute certificate is computed for nothing.
* **Staged**: each output is written under a hidden temporary name beside its target
  (``.plan.<random>.partial.json``, a folder ``.certificate.<random>.partial``), with the
  target's suffix so that writers choosing the format from it still work.
* **Committed only on success**: :meth:`RunOutputs.commit` renames every staged output over its
  target (a folder's files are moved into an existing folder). A run that fails, raises or is
  interrupted leaves nothing that looks like a result: the staged names are removed, with the
  folders this run created to hold them. A user's pre-existing files are never deleted; at
  most a file of the same name is replaced on success, as re-running a command always did.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import shutil
from pathlib import Path
from types import TracebackType

from quadsafe_ros.errors import ParameterError, QuadsafeError
from quadsafe_ros.files.atomic import create_unique

__all__ = ["FIGURE_FORMATS", "OutputPathError", "RunOutputs", "check_output_file", "check_output_folder"]

# The formats matplotlib's savefig writes without extra packages (FigureCanvasBase.filetypes;
# the core does not import matplotlib).
FIGURE_FORMATS = ("eps", "jpeg", "jpg", "pdf", "pgf", "png", "ps", "raw", "rgba", "svg", "svgz", "tif", "tiff", "webp")


def _check_matplotlib(option: str) -> None:
    if importlib.util.find_spec("matplotlib") is None:
        raise OutputPathError(option, "figures need matplotlib: pip install 'quadsafe-ros[plot]'")


class OutputPathError(ParameterError):
    """An output path that cannot be written; ``field`` is the option (``--out``)."""


def _first_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_parent(path: Path, option: str) -> None:
    """The folder that will hold ``path`` exists as a writable folder, or can be created."""
    parent = path.parent if str(path.parent) else Path(".")
    anchor = _first_existing(parent)
    if not anchor.is_dir():
        raise OutputPathError(option, f"{path}: {anchor} is a file, not a folder")
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise OutputPathError(option, f"{path}: cannot write into {anchor} (permission denied)")


def check_output_file(path: str | os.PathLike[str], option: str, *, figure: bool = False) -> Path:
    """``path`` as a file the run may write (see the module docstring), else :class:`OutputPathError`.

    With ``figure``, its suffix must be one of FIGURE_FORMATS (and matplotlib installed).
    """
    p = Path(path)
    if str(path) == "" or p.name in ("", ".", ".."):
        raise OutputPathError(option, f"{str(path)!r} is not a file name")
    if p.is_dir():
        raise OutputPathError(option, f"{p} is a directory; give a file name")
    if p.exists() and not p.is_file():
        raise OutputPathError(option, f"{p} exists and is not a regular file (a device, a socket?): not writing it")
    _check_parent(p, option)
    if figure:
        _check_matplotlib(option)
        fmt = p.suffix[1:].lower()
        if fmt not in FIGURE_FORMATS:
            got = f"'.{fmt}'" if fmt else "no suffix"
            raise OutputPathError(option, f"{p}: {got} is not a figure format (use .png, .pdf or .svg)")
    return p


def check_output_folder(
    path: str | os.PathLike[str], option: str, *, must_not_exist: bool = False, figures: bool = False
) -> Path:
    """``path`` as a folder the run may create or write into, else :class:`OutputPathError`.

    With ``figures``, matplotlib must be installed.
    """
    p = Path(path)
    if str(path) == "":
        raise OutputPathError(option, "'' is not a folder name")
    if figures:
        _check_matplotlib(option)
    if p.exists():
        if must_not_exist:
            raise OutputPathError(option, f"{p} already exists (choose another name)")
        if not p.is_dir():
            raise OutputPathError(option, f"{p} is a file, not a folder")
        if not os.access(p, os.W_OK | os.X_OK):
            raise OutputPathError(option, f"cannot write into {p} (permission denied)")
        return p
    _check_parent(p, option)
    return p


class RunOutputs:
    """The outputs of one run, staged under temporary names until :meth:`commit` (module docstring)."""

    def __init__(self) -> None:
        self._staged: list[tuple[Path, Path, bool]] = []  # (staged, target, is_folder)
        self._created: list[Path] = []  # folders made to hold outputs, outermost first
        self.committed = False

    def __enter__(self) -> RunOutputs:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        if not self.committed:
            self.discard()

    def _make_parents(self, folder: Path, option: str) -> None:
        missing = []
        p = folder
        while not p.exists():
            missing.append(p)
            p = p.parent
        for d in reversed(missing):
            try:
                d.mkdir()
            except OSError as exc:
                raise OutputPathError(option, f"cannot create the folder {d} ({exc.strerror or exc})") from None
            self._created.append(d)

    def file(self, path: str | os.PathLike[str], option: str, *, figure: bool = False) -> Path:
        """Check ``path`` and return the staged name to write it under (renamed to ``path`` on commit)."""
        target = check_output_file(path, option, figure=figure)
        parent = target.parent
        self._make_parents(parent, option)
        try:
            staged = create_unique(parent, f".{target.stem}.", f".partial{target.suffix}")
        except OSError as exc:
            raise OutputPathError(option, f"{target}: cannot write ({exc.strerror or exc})") from None
        self._staged.append((staged, target, False))
        return staged

    def folder(self, path: str | os.PathLike[str], option: str, *, figures: bool = False) -> Path:
        """Check ``path`` and return a staged folder to write into (its files move to ``path`` on commit)."""
        target = check_output_folder(path, option, figures=figures)
        parent = target.parent
        self._make_parents(parent, option)
        try:
            staged = create_unique(parent, f".{target.name}.", ".partial", directory=True)
        except OSError as exc:
            raise OutputPathError(option, f"{target}: cannot write ({exc.strerror or exc})") from None
        self._staged.append((staged, target, True))
        return staged

    def target(self, staged: Path) -> Path:
        """The real name of a staged output (for messages)."""
        for s, t, _ in self._staged:
            if s == staged:
                return t
        raise KeyError(staged)

    def commit(self) -> None:
        """Rename every staged output over its target; the run succeeded."""
        try:
            for staged, target, is_folder in self._staged:
                if not is_folder:
                    os.replace(staged, target)
                elif not target.exists():
                    os.rename(staged, target)
                else:
                    for entry in sorted(staged.iterdir()):
                        dest = target / entry.name
                        if entry.is_dir() and dest.exists():
                            raise OSError(17, f"{dest} exists")
                        os.replace(entry, dest)
                    staged.rmdir()
        except OSError as exc:
            raise QuadsafeError(f"cannot move the outputs into place: {exc.strerror or exc}") from None
        self.committed = True
        self._staged.clear()
        self._created.clear()

    def discard(self) -> None:
        """Remove every staged output and the folders made for them (never anything else)."""
        for staged, _target, is_folder in reversed(self._staged):
            if is_folder:
                shutil.rmtree(staged, ignore_errors=True)
            else:
                staged.unlink(missing_ok=True)
        self._staged.clear()
        for folder in reversed(self._created):
            with contextlib.suppress(OSError):
                folder.rmdir()  # only when empty: something else may have written there meanwhile
        self._created.clear()
