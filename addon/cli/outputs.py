"""Output files written all or nothing: checked before any work, written to temporaries, renamed at the end.

A command declares every file it will write in one ``OutputSet`` before it opens the scene. The set
refuses a path that is one of the inputs (or another output), a folder, or a place that cannot be
written, so a mistake costs nothing. Each output is written to a temporary file in its own folder and
only ``commit()`` renames them into place (``os.replace`` is atomic on one file system): a failure
half-way (full disk, an error in a later output) leaves every earlier file as it was.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from .main import CLIError


def _same_file(a: Path, b: Path) -> bool:
    if a.resolve() == b.resolve():
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)  # hard links too
    except OSError:
        return False


def check_writable(path: str | Path, flag: str = "output", inputs: list[str | Path] = ()) -> Path:
    """``path`` as a Path once it is known to be writable and not an input; CLIError otherwise.

    Missing parent folders are allowed when they can be created (nothing is created here).
    """
    out = Path(path).expanduser()
    if not str(path).strip():
        raise CLIError(f"{flag} is empty: give a file name")
    for inp in inputs:
        if _same_file(out, Path(inp)):
            raise CLIError(f"{flag} {path} is the input file: it would be overwritten; write somewhere else")
    if out.is_dir():
        raise CLIError(f"{flag} {path} is a folder: give a file name inside it")
    folder = out.parent
    while not folder.exists():  # the first existing ancestor must let us create the rest
        if folder.parent == folder:
            break
        folder = folder.parent
    if not folder.is_dir():
        raise CLIError(f"{flag} {path}: {folder} is not a folder")
    if not _can_create_in(folder):
        raise CLIError(f"{flag} {path}: the folder {folder} is not writable; choose another place")
    if out.exists() and not os.access(out, os.W_OK):
        raise CLIError(f"{flag} {path} is read-only; choose another name or make it writable")
    return out


def _can_create_in(folder: Path) -> bool:
    """Try it: permission bits do not tell for root, read-only mounts or special file systems."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".c3rc-probe.", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(probe)
    return True


def check_folder(path: str | Path, flag: str = "--out", inputs: list[str | Path] = ()) -> Path:
    """An output folder (existing or creatable, writable, not a file); CLIError otherwise."""
    out = Path(path).expanduser()
    if out.exists() and not out.is_dir():
        raise CLIError(f"{flag} {path} is a file, not a folder: give a folder for the report")
    if out.is_dir():
        if not _can_create_in(out):
            raise CLIError(f"{flag} {path}: the folder is not writable; choose another place")
        return out
    check_writable(out, flag, inputs)  # the nearest existing ancestor must be writable
    return out


def stage_folder(out: Path, write: Callable[[Path], list[Path]]) -> list[Path]:
    """Run ``write(staging_folder)`` and move what it wrote into ``out`` only once all of it exists."""
    import shutil

    out = Path(out)
    parent = out.parent
    parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=parent))
    try:
        written = write(stage)
        out.mkdir(parents=True, exist_ok=True)
        moved = []
        for f in written:
            os.replace(f, out / f.name)
            moved.append(out / f.name)
        return moved
    except OSError as exc:
        raise CLIError(f"cannot write {out}: {exc.strerror or exc}; earlier files are unchanged") from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)


class OutputSet:
    """The files one command writes, validated up front and put in place together by ``commit``."""

    def __init__(self, inputs: list[str | Path] = ()) -> None:
        self.inputs = [Path(p) for p in inputs]
        self._paths: dict[Path, str] = {}  # resolved target -> flag
        self._pending: list[tuple[Path, Path]] = []  # (temporary, target)

    def add(self, path: str | Path | None, flag: str) -> Path | None:
        """Declare an output (None: not asked for); CLIError if it is an input, a duplicate or unwritable."""
        if path is None:
            return None
        out = check_writable(path, flag, self.inputs)
        key = out.resolve()
        if key in self._paths:
            raise CLIError(f"{flag} and {self._paths[key]} are the same file {path}: give each its own name")
        self._paths[key] = flag
        return out

    def write(self, path: str | Path, writer: Callable[[Path], None]) -> None:
        """Run ``writer(temporary_path)``; the result goes to ``path`` on ``commit``."""
        target = Path(path).expanduser()
        if target.resolve() not in self._paths:
            raise ValueError(f"{path} was not declared with add()")
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            # The target's suffix last, for writers that pick the format from the name (savefig).
            fd, tmp = tempfile.mkstemp(
                prefix=f".{target.name}.", suffix=f".tmp{target.suffix}", dir=target.parent
            )
            os.close(fd)
        except OSError as exc:
            self.discard()
            raise CLIError(f"cannot write {path}: {exc.strerror or exc}") from None
        tmp_path = Path(tmp)
        self._pending.append((tmp_path, target))
        try:
            writer(tmp_path)
        except OSError as exc:
            self.discard()
            raise CLIError(
                f"cannot write {path}: {exc.strerror or exc}; earlier files are unchanged"
            ) from None

    def write_bytes(self, path: str | Path, data: bytes) -> None:
        self.write(path, lambda p: p.write_bytes(data))

    def write_text(self, path: str | Path, text: str) -> None:
        self.write(path, lambda p: p.write_text(text))

    def write_json(self, path: str | Path, data: object) -> None:
        self.write_text(path, json.dumps(data, indent=2) + "\n")

    def commit(self) -> None:
        """Rename every temporary into place (keeping an existing file's permission bits)."""
        try:
            for tmp, target in self._pending:
                mode = target.stat().st_mode & 0o777 if target.exists() else 0o666 & ~_umask()
                os.chmod(tmp, mode)
                os.replace(tmp, target)
        except OSError as exc:
            self.discard()
            raise CLIError(f"cannot put the outputs in place: {exc.strerror or exc}") from None
        self._pending.clear()

    def discard(self) -> None:
        """Remove the temporaries: nothing of this set reaches its target."""
        for tmp, _target in self._pending:
            try:
                tmp.unlink()
            except OSError:
                pass
        self._pending.clear()

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, exc_type: object, *_rest: object) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_one(path: str | Path, flag: str, text: str, inputs: list[str | Path] = ()) -> None:
    """A single text output, checked and written atomically."""
    with OutputSet(inputs) as outs:
        outs.add(path, flag)
        outs.write_text(path, text)
