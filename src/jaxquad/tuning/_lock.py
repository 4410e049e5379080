"""The job folder's lock, ``<out>/.lock``: one job at a time writes a folder.

The lock file holds the running job's pid and name. A second job on the same folder is a
:class:`JobError` naming them; a lock whose pid is no longer alive (a killed job's) is
taken over with a note. The lock is removed when the job ends, however it ends.
"""

from __future__ import annotations

import contextlib
import json
import os

from jaxquad._io import TMP_TAG
from jaxquad.tuning._job import JobError

FILE = ".lock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def _holder(path) -> tuple[int, str] | None:
    """(pid, job) of an existing lock; None when unreadable (a lock cut short)."""
    try:
        with open(path) as fh:
            info = json.load(fh)
        return int(info["pid"]), str(info["job"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _try_create(path, job_name) -> bool:
    """Create the lock with its content in one step (a hard link of a complete file), so
    no other process ever reads a half-written lock; False if one exists."""
    tmp = f"{path}{TMP_TAG}{os.getpid()}"  # remove_orphans clears it if we are killed here
    with open(tmp, "w") as fh:
        json.dump({"pid": os.getpid(), "job": job_name}, fh)
    try:
        os.link(tmp, path)
    except FileExistsError:
        return False
    finally:
        os.remove(tmp)
    return True


def acquire(out, job_name, log) -> str:
    """Create ``out``/.lock for this process, taking over a stale one; returns its path."""
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, FILE)
    while not _try_create(path, job_name):
        holder = _holder(path)
        if holder is not None and _alive(holder[0]):
            raise JobError(
                f"{out}: job {holder[1]!r} (pid {holder[0]}) is running in this folder; "
                "wait for it or choose another --out"
            )
        who = "an unreadable lock" if holder is None else f"job {holder[1]!r} (pid {holder[0]})"
        log.note(f"{path}: taking over the stale lock of {who}, which is no longer running")
        with contextlib.suppress(FileNotFoundError):
            os.remove(path)
    return path


@contextlib.contextmanager
def job_lock(out, job_name, log):
    """Hold ``out``/.lock while the block runs (also through errors and Ctrl-C)."""
    path = acquire(out, job_name, log)
    try:
        yield path
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.remove(path)
