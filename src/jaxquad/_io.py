"""Files: atomic writes that clean up after themselves, JSON and CSV, gain files, the
machine's description. The one place every application writes through."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import platform
import tempfile

import numpy as np

TMP_TAG = ".tmp-"  # the marker of this module's temporary files (see remove_orphans)


def atomic_write(path, data: str | bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, fsync, then rename over ``path``.

    A reader sees the old file or the new one, never a part. On any failure the temporary
    file is removed and the error propagates. The folder is created if missing."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}{TMP_TAG}", dir=folder)
    try:
        os.chmod(tmp, _mode_of(path))
        with os.fdopen(fd, "wb" if isinstance(data, bytes) else "w") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def _mode_of(path) -> int:
    """The existing file's permissions, else what open() would give (0o666 less the umask)."""
    try:
        return os.stat(path).st_mode & 0o777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def parse_seeds(text: str) -> list[int]:
    """'0-15' or '0,3,7' (ranges inclusive, ascending) -> non-negative ints; ValueError
    (without a field name: the caller adds its own) on anything else."""
    out = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            a, b = (int(lo), int(hi)) if sep else (int(part), int(part))
        except ValueError:
            raise ValueError(f"expected e.g. 0-15 or 0,1,2, got {text!r}") from None
        if b < a:
            raise ValueError(f"range {part.strip()} is descending; write {b}-{a}")
        out += range(a, b + 1)
    return out


def remove_orphans(folder) -> list[str]:
    """Delete the temporary files a killed :func:`atomic_write` left in ``folder``;
    returns their names."""
    gone = []
    if os.path.isdir(folder):
        for name in sorted(os.listdir(folder)):
            if name.startswith(".") and TMP_TAG in name:
                with contextlib.suppress(OSError):
                    os.remove(os.path.join(folder, name))
                    gone.append(name)
    return gone


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def json_text(data, allow_nan: bool = False, indent: int = 2) -> str:
    """``data`` as JSON text with a final newline (NumPy scalars and arrays included)."""
    return json.dumps(data, indent=indent, allow_nan=allow_nan, default=_json_default) + "\n"


def write_json(path, data, allow_nan: bool = False, indent: int = 2) -> None:
    atomic_write(path, json_text(data, allow_nan, indent))


def read_json(path, what: str = "file"):
    """Parsed JSON; ``ValueError`` naming ``what`` and the path when unreadable or invalid."""
    try:
        with open(path) as fh:
            return json.load(fh)
    except OSError as e:
        raise ValueError(f"{what}: cannot read {os.fspath(path)!r}: {e.strerror}") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{what}: {os.fspath(path)!r} is not valid JSON ({e.msg})") from None


def csv_text(rows, columns) -> str:
    """Rows (dicts) as CSV text; floats written with ``repr`` so they read back exactly."""
    lines = [",".join(columns)]
    for r in rows:
        lines.append(
            ",".join(repr(r[c]) if isinstance(r[c], float) else str(r[c]) for c in columns)
        )
    return "\n".join(lines) + "\n"


def write_csv(path, rows, columns) -> None:
    atomic_write(path, csv_text(rows, columns))


def read_csv(path) -> list[dict]:
    """Rows of a file written by :func:`write_csv`, numbers parsed back."""
    import csv

    def num(v):
        try:
            f = float(v)
        except ValueError:
            return v
        return int(f) if v.lstrip("-").isdigit() else f

    with open(path, newline="") as fh:
        return [{k: num(v) for k, v in r.items()} for r in csv.DictReader(fh)]


def read_gains(path, dtype=None):
    """A gains file: a JSON object with exactly the six ``Gains`` fields (docs/model.md §9).

    ``ValueError`` names the file and the missing, unknown or non-numeric field."""
    from jaxquad._gains import Gains, check_gains

    values = read_json(path, "gains")
    if not isinstance(values, dict):
        raise ValueError(f"gains: {os.fspath(path)!r} must hold a JSON object of gains")
    missing = [k for k in Gains._fields if k not in values]
    if missing:
        raise ValueError(
            f"gains: {os.fspath(path)!r} lacks {', '.join(missing)}; a gains file names all "
            f"six: {', '.join(Gains._fields)}"
        )
    check_numbers(values, "gains")
    gains = Gains.from_dict(values, dtype=dtype)
    check_gains(gains)
    return gains


def check_numbers(values: dict, what: str) -> None:
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{what}.{name}: must be a number, got {value!r}")


def config_settings(cfg) -> dict:
    """A JSON-able dict of a Config's fields."""
    out = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if f.name == "path" and not isinstance(v, str):
            v = repr(v)
        elif f.name == "path_params":
            v = dict(v)
        elif isinstance(v, tuple):
            v = list(v)
        out[f.name] = v
    return out


def finite_or_none(v):
    """``float(v)``, or None where ``v`` is None or not finite (JSON has no NaN)."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _cpu_model() -> str | None:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def _version(module: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(module)
    except PackageNotFoundError:
        return None


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def machine_info() -> dict:
    """Cores, CPU model, JAX devices, versions and load of the machine running this."""
    import jax

    backend = jax.default_backend()
    accel = "no GPU" if backend == "cpu" else f"{backend}: {jax.devices()[0].device_kind}"
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover
        load = None
    return {
        "summary": f"{usable_cores()}-core CPU ({_cpu_model()}), {accel}",
        "cores": usable_cores(),
        "cpu": _cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jaxlib": _version("jaxlib"),
        "numpy": np.__version__,
        "backend": backend,
        "device_count": jax.device_count(),
        "devices": [getattr(d, "device_kind", str(d)) for d in jax.devices()],
        "XLA_FLAGS": os.environ.get("XLA_FLAGS"),
        "load_average": load,
    }
