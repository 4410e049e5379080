"""The job's checkpoint, ``<out>/checkpoint.npz``: where a killed job resumes from.

One ``.npz`` holds ``meta`` (JSON: the job's source hash, its search settings, its phase,
the history and refinement rows so far, their timings) and every array of the search
state (the GA's under ``ga.``, CMA-ES's under ``cmaes.``) and, during the refinement, of
``_refine.RefineState``, each under its field path (``ga.best_x``, ``cmaes.cov``,
``refine.opt_state[1][0].mu``, ...). It is written through :func:`jaxquad._io.atomic_write`,
so a reader sees the old checkpoint or the new one. A checkpoint that cannot be read back
whole is a :class:`JobError` naming the file.
"""

from __future__ import annotations

import io
import json
import os
import zipfile

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad._io import atomic_write
from jaxquad.tuning._job import JobError
from jaxquad.tuning._refine import RefineState

FILE = "checkpoint.npz"
META_KEYS = ("source_hash", "phase", "history", "refine")


def checkpoint_path(out) -> str:
    return os.path.join(out, FILE)


def damaged(out, why) -> JobError:
    return JobError(
        f"{checkpoint_path(out)}: damaged checkpoint ({why}); rerun without --resume "
        "to start the job afresh"
    )


def named_arrays(prefix: str, tree) -> dict:
    """{prefix + field path: array} for every leaf of ``tree``."""
    leaves = jax.tree_util.tree_flatten_with_path(tree)[0]
    return {prefix + jax.tree_util.keystr(p): np.asarray(v) for p, v in leaves}


def restore(out, arrays: dict, prefix: str, template, to_array=jnp.asarray):
    """The pytree shaped like ``template`` whose leaves are ``to_array(arrays[prefix +
    path])`` (JAX arrays; ``np.asarray`` keeps a host state's NumPy arrays, float64
    included, whatever the precision)."""
    paths, tree = jax.tree_util.tree_flatten_with_path(template)
    leaves = []
    for path, like in paths:
        name = prefix + jax.tree_util.keystr(path)
        if name not in arrays:
            raise damaged(out, f"no array {name}")
        value = arrays[name]
        if value.shape != np.shape(like) or value.dtype != np.asarray(like).dtype:
            raise damaged(out, f"{name} is {value.dtype}{list(value.shape)}, expected "
                          f"{np.asarray(like).dtype}{list(np.shape(like))}")  # fmt: skip
        leaves.append(to_array(value))
    return jax.tree_util.tree_unflatten(tree, leaves)


def save_checkpoint(
    out, meta: dict, search_state, refine: RefineState | None = None, prefix: str = "ga"
) -> None:
    """Write meta, the search state (its arrays under ``prefix``, the method's name) and
    (if given) the refinement state, atomically."""
    arrays = named_arrays(prefix, search_state)
    if refine is not None:
        arrays.update(named_arrays("refine", refine))
    buf = io.BytesIO()
    np.savez(buf, meta=np.asarray(json.dumps(meta)), **arrays)
    atomic_write(checkpoint_path(out), buf.getvalue())


def load_checkpoint(out) -> tuple[dict, dict] | None:
    """(meta, arrays) of ``out``'s checkpoint; None when there is none. A file that is
    truncated, empty or not a checkpoint raises :func:`damaged`."""
    path = checkpoint_path(out)
    if not os.path.exists(path):
        return None
    if not zipfile.is_zipfile(path):  # empty, cut before its directory, or not one at all
        raise damaged(out, "empty file" if os.path.getsize(path) == 0 else "not an .npz archive")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = json.loads(str(arrays.pop("meta")))
    except Exception as e:  # zip, npy, JSON and key errors alike: the file is not whole
        why = " ".join(str(e).split())  # one line
        raise damaged(out, f"{type(e).__name__}: {why}" if why else type(e).__name__) from None
    if not isinstance(meta, dict) or any(k not in meta for k in META_KEYS):
        raise damaged(out, f"its meta lacks one of {', '.join(META_KEYS)}")
    return meta, arrays
