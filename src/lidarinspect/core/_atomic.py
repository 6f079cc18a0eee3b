"""Write-to-temporary-then-rename, so a failure or a kill never leaves a half-written output."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .errors import LidarInspectError, WriteError

__all__ = ["atomic_path"]


@contextlib.contextmanager
def atomic_path(dest: str | os.PathLike, *, fresh: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``dest``; on success rename it onto ``dest``.

    With ``fresh=True`` the yielded path does not exist yet (for writers that create
    a file or folder themselves and refuse an existing one).

    On any exception the temporary file (or folder) is removed and ``dest`` is left
    untouched; OS errors are re-raised as :class:`WriteError` naming ``dest``.
    """
    dest = Path(dest)
    parent = dest.parent if str(dest.parent) else Path(".")
    if not parent.is_dir():
        raise WriteError(f"folder {parent} does not exist; create it first", dest)
    if fresh:
        tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".part", dir=parent))
        tmp.rmdir()  # writers that must create the path themselves (rosbags) get a free name
    else:
        fd, name = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".part", dir=parent)
        os.close(fd)
        tmp = Path(name)
    try:
        yield tmp
        if tmp.is_file():  # mkstemp makes 0600 files; give the output the usual umask permissions
            os.chmod(tmp, 0o666 & ~_umask())
        if fresh and dest.is_dir():
            import shutil

            shutil.rmtree(dest)
        os.replace(tmp, dest)
    except BaseException as exc:
        _remove(tmp)
        if isinstance(exc, OSError):
            raise WriteError(f"cannot write: {exc.strerror or exc}", dest) from exc
        if isinstance(exc, LidarInspectError) and exc.path is None:
            exc.path = dest
            exc.args = (f"{dest}: {exc.detail}",)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _remove(path: Path) -> None:
    if path.is_dir():
        import shutil

        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
