"""Writing output files so that a failure leaves nothing half-written.

Every file is written to a temporary file in its own folder and renamed into place (``write_atomically``),
so a full disk or a crash leaves the file that was there before. A command with several outputs stages them
all (``staged``) and renames them only when every one was written, so a refused picture does not leave the
graph it goes with behind. An operating-system error names the file. A path that exists and is not a regular
file (``/dev/null``, a pipe) is written directly: it cannot be replaced, and nothing is left half-written in it.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Callable, Iterator

from f3dsg.errors import InvalidInputError


def _temporary(path: Path) -> Path:
    handle, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".partial{path.suffix}")
    os.close(handle)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(name, 0o666 & ~umask)  # as a plain open() would have made it, not mkstemp's 0600
    return Path(name)


def write_atomically(path: str | Path, write: Callable[[Path], None]) -> Path:
    """``write(p)`` to a temporary ``p`` beside ``path``, then rename it to ``path``; an ``OSError`` becomes an
    ``InvalidInputError`` that names ``path``."""
    path = Path(path)
    try:
        if path.exists() and not path.is_file():
            write(path)
            return path
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = _temporary(path)
        try:
            write(temporary)
            os.replace(temporary, path)
        except BaseException:
            temporary.unlink(missing_ok=True)
            raise
    except OSError as err:
        raise InvalidInputError(f"cannot write {path}: {err.strerror or err}") from None
    return path


def write_text(path: str | Path, text: str) -> Path:
    """UTF-8 text, written whole or not at all."""
    return write_atomically(path, lambda p: p.write_text(text, encoding="utf-8"))


@contextlib.contextmanager
def staged() -> Iterator[Callable[[str | Path], Path]]:
    """``with staged() as output: write(output(path))…``: each ``output(path)`` is a temporary beside ``path``,
    and all of them are renamed into place when the block ends without an error (else all are removed)."""
    pending: list[tuple[Path, Path]] = []

    def output(path: str | Path) -> Path:
        path = Path(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            temporary = path if path.exists() and not path.is_file() else _temporary(path)
        except OSError as err:
            raise InvalidInputError(f"cannot write {path}: {err.strerror or err}") from None
        pending.append((temporary, path))
        return temporary

    try:
        yield output
    except BaseException:
        for temporary, path in pending:
            if temporary != path:
                temporary.unlink(missing_ok=True)
        raise
    for temporary, path in pending:
        if temporary != path:
            try:
                os.replace(temporary, path)
            except OSError as err:
                raise InvalidInputError(f"cannot write {path}: {err.strerror or err}") from None
