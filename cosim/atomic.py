"""Result files are written whole or not at all (a temporary file beside the target, then a
rename), and one that cannot be read back says which file it is."""

from __future__ import annotations

import glob
import io
import json
import os
import tempfile
from pathlib import Path

__all__ = ["ResultFileError", "read_json", "write_atomic", "write_npz", "pid_running"]


class ResultFileError(ValueError):
    """A result file on disk that is not what it should be (hand-edited, from another tool)."""


def read_json(path: str | Path):
    """The JSON in ``path``; a file that does not parse raises :class:`ResultFileError` naming it."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ResultFileError(f"{path}: not a readable result file ({exc}); delete it to have it "
                              "computed again") from exc


def write_atomic(path: str | Path, data: bytes | str) -> Path:
    """Write ``data`` to ``path`` atomically (creating the directory); text is UTF-8.

    The temporary file is named ``.NAME.PID.XXXX.tmp``; ones left by a killed process (whose
    PID no longer runs) are removed first. The file gets the mode a plain ``open`` would
    give it (0666 less the umask), not the temporary file's 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_orphans(path)
    payload = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(payload)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _umask() -> int:
    """The process's umask (read from /proc where it can be: setting it to read it back is
    not safe beside other threads)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _remove_orphans(path: Path) -> None:
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        pid = tmp.name[len(path.name) + 2:].split(".")[0]
        if pid.isdigit() and not pid_running(int(pid)):
            tmp.unlink(missing_ok=True)


def pid_running(pid: int) -> bool:
    """Is process ``pid`` running (or a zombie not yet reaped)?"""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def write_npz(path: str | Path, arrays: dict) -> Path:
    """Write named arrays as a compressed ``.npz`` archive, atomically."""
    import numpy as np

    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return write_atomic(path, buffer.getvalue())
