"""Output files of a command: checked before the work, written atomically, all or nothing.

:class:`Outputs` collects the files one command writes. Before the (possibly long) work,
:meth:`Outputs.check_file` / :meth:`Outputs.check_dir` make sure that each path can be
written (it is not a directory, and a file can be created in its nearest existing
directory: a probe file is created and removed again). Each output is then written to a
temporary file in its own directory (:meth:`Outputs.path`, :meth:`Outputs.staging_dir`)
and renamed into place only when the whole command succeeded (``os.replace``, atomic on
POSIX); on any failure the temporary files, and directories created for them, are removed,
so a failed command leaves nothing behind and a reader never sees a half-written file.

The standard library's ``tempfile`` + ``os.replace`` is the whole mechanism (the
``atomicwrites`` package did the same for one file and is no longer maintained).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path


_UMASK = os.umask(0)
os.umask(_UMASK)


class OutputError(OSError):
    """An output path cannot be written (one line, naming the flag and the path)."""


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def _probe(directory: Path, what: str) -> None:
    if not directory.is_dir():
        raise OutputError(f"{what}: {str(directory)!r} is not a directory")
    try:
        fd, name = tempfile.mkstemp(dir=directory, prefix=".sma-grip-probe-")
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        raise OutputError(f"{what}: cannot write into {str(directory)!r}: {exc.strerror or exc}") from None


class Outputs:
    """The output files of one command (see the module docstring). Use as a context manager:
    the outputs are committed when the block ends normally, rolled back when it raises."""

    def __init__(self) -> None:
        self._files: list[tuple[Path, Path]] = []      # (temporary, final)
        self._staging: list[tuple[Path, Path]] = []    # (staging dir, final dir)
        self._made: list[Path] = []                    # directories created, outermost first

    # -- checks before the work
    @staticmethod
    def check_file(path: str | os.PathLike | None, flag: str) -> Path | None:
        """Raise :class:`OutputError` unless ``path`` can be written as a file."""
        if path is None:
            return None
        p = Path(path)
        if p.is_dir():
            raise OutputError(f"{flag} {str(p)!r} is a directory, not a file name")
        if not p.parent.is_dir():  # a typo in a directory name fails before any work (no silent mkdir)
            raise OutputError(f"{flag} {str(p)!r}: directory {str(p.parent)!r} does not exist")
        _probe(p.parent, f"{flag} {str(p)!r}")
        return p

    @staticmethod
    def check_dir(path: str | os.PathLike | None, flag: str) -> Path | None:
        """Raise :class:`OutputError` unless files can be written into directory ``path``."""
        if path is None:
            return None
        p = Path(path)
        if p.exists() and not p.is_dir():
            raise OutputError(f"{flag} {str(p)!r} is a file, not a directory")
        _probe(_nearest_existing(p), f"{flag} {str(p)!r}")
        return p

    # -- writing
    def _mkdirs(self, d: Path) -> None:
        missing = []
        p = d.absolute()
        while not p.exists():
            missing.append(p)
            p = p.parent
        for m in reversed(missing):
            m.mkdir()
            self._made.append(m)

    def path(self, final: str | os.PathLike) -> Path:
        """A temporary file beside ``final`` to write now; renamed to ``final`` at commit."""
        final = Path(final)
        self._mkdirs(final.parent)
        fd, name = tempfile.mkstemp(dir=final.parent, prefix=f".{final.name}.", suffix=f".tmp{final.suffix}")
        os.close(fd)
        os.chmod(name, 0o666 & ~_UMASK)   # as a plain open() would have created it (mkstemp: 0600)
        self._files.append((Path(name), final))
        return Path(name)

    def write_text(self, final: str | os.PathLike, text: str) -> None:
        self.path(final).write_text(text)

    def staging_dir(self, final_dir: str | os.PathLike) -> Path:
        """A temporary directory inside ``final_dir``: every file written into it moves into
        ``final_dir`` at commit."""
        final_dir = Path(final_dir)
        self._mkdirs(final_dir)
        d = Path(tempfile.mkdtemp(dir=final_dir, prefix=".sma-grip-staging-"))
        self._staging.append((d, final_dir))
        return d

    # -- the end
    def commit(self) -> None:
        for tmp, final in self._files:
            os.replace(tmp, final)
        for d, final_dir in self._staging:
            for f in sorted(d.iterdir()):
                os.replace(f, final_dir / f.name)
            d.rmdir()
        self._files, self._staging, self._made = [], [], []

    def rollback(self) -> None:
        for tmp, _ in self._files:
            try:
                tmp.unlink()
            except OSError:
                pass
        for d, _ in self._staging:
            shutil.rmtree(d, ignore_errors=True)
        for m in reversed(self._made):
            try:
                m.rmdir()
            except OSError:
                pass
        self._files, self._staging, self._made = [], [], []

    def __enter__(self) -> "Outputs":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            try:
                self.commit()
            except BaseException:
                self.rollback()
                raise
        else:
            self.rollback()
