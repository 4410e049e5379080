"""The compiled step keeps its values computed once under a user's jit (docs/model.md §10).

Under an outer ``jax.jit`` the plant's constants and the reference grid are compile-time
constants, so a "one" built from them folds to 1 and ``computed_once`` does nothing: the
attitude trig, rotation and drag are then recomputed in every kernel that reads them, and
the step body has about half the kernels (each several times larger) and runs at about
half the speed. The loop's one is built from the scan's step index
(``_vector.run_time_one``), which no outer trace makes constant. These tests read the
inner loop body of the compiled HLO (``benchmarks.profile.loops``), called directly and
under a user's jit.
"""

import jax
import jax.numpy as jnp
import pytest

import jaxquad as jq
import jaxquad._rollout
from benchmarks import profile
from benchmarks._util import bench_winds, gains_for

GAINS = gains_for(2, "float32")
WINDS = bench_winds(8)


def _body_kernels(compiled) -> int:
    """Kernels of one iteration of the loop run most often (the step body)."""
    _, _, hist = max(profile.loops(compiled.as_text()), key=lambda loop: loop[1])
    return sum(hist.values())


def _direct_and_user(cfg) -> tuple[int, int]:
    direct = jq.lower(GAINS, cfg, WINDS).compile()
    user = jax.jit(lambda g, w: jq.evaluate(g, cfg, w).ise).lower(GAINS, WINDS).compile()
    return _body_kernels(direct), _body_kernels(user)


@pytest.fixture(scope="module")
def rigid():
    return _direct_and_user(jq.Config.flight(law=2, duration=0.5))


def test_user_jit_keeps_the_values_computed_once(rigid):
    """The rigid-body preset's step body under a user's jit has the kernels of the direct
    call's, within 10% (at revision 0514dd1, whose one was plant.mass / plant.mass: 140
    direct, 78 under jit)."""
    direct, user = rigid
    assert user >= 0.9 * direct, (direct, user)


def test_the_check_fails_when_the_one_folds(rigid, monkeypatch):
    """With the loop's one a constant (what an outer trace made of plant.mass /
    plant.mass), XLA folds the division away and the body loses its computed-once kernels:
    the check above would fail."""
    monkeypatch.setattr(jaxquad._rollout, "run_time_one", lambda k, dtype: jnp.ones((), dtype))
    folded, _ = _direct_and_user(jq.Config.flight(law=2, duration=0.55))  # a fresh trace
    assert folded < 0.9 * rigid[0], (rigid, folded)
