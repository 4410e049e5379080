"""The flight presets fly the results recorded in tests/data/flight_digest.npz.

A change to the step that claims to keep the model as it is (a faster kernel layout, a
value computed once instead of per component) must keep the ISE of these flights to
rounding: float64 to 1e-10 relative, float32 to 1e-4 (XLA:CPU may order a sum or fuse a
multiply-add differently on another processor). A change that means to move the results
records the new ones with ``python -m benchmarks digest --batch 16 --duration 2 --cases
flight-rigid-law2,flight-nonholonomic-law2,flight-rigid-law1,flight-rigid-law2-figure8
--save tests/data/flight_digest.npz`` and says why in its commit.

The cases pin what a 2-s helix cannot. On the helix chi_ref_ddot = 0, where law 2's exact
integral (docs/model.md §13) equals the paper's: the figure8 case is there for it. The
law-1 case pins law 1 and its bumpless start (§5), which sets its first seconds. The
mutations they catch, measured with the same digest (``--flight-set``, float64):
``law2_integral="paper"`` moves the figure8 flights' ISE by up to 13%,
``law1_start="reference"`` moves law 1's by up to 4.3x; the helix cases stay within
1.2e-14 of theirs under either.
"""

import os

import numpy as np
import pytest

from benchmarks import digest

REFERENCE = os.path.join(os.path.dirname(__file__), "data", "flight_digest.npz")
CASES = (
    "flight-rigid-law2",
    "flight-nonholonomic-law2",
    "flight-rigid-law1",
    "flight-rigid-law2-figure8",
)
RTOL = {"float32": 1e-4, "float64": 1e-10}


@pytest.fixture(scope="module")
def recorded():
    with np.load(REFERENCE) as f:
        meta = str(f["meta"])
        arrays = {k: f[k] for k in f.files if k != "meta"}
    assert '"batch": 16' in meta and '"duration": 2.0' in meta
    return arrays


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_the_flight_presets_fly_their_recorded_results(recorded, dtype):
    now = digest.compute(16, 2.0, cases=CASES, dtypes=(dtype,))
    for case in CASES:
        key = f"{dtype}.{case}"
        assert now[key].dtype == np.dtype(dtype)
        np.testing.assert_allclose(now[key], recorded[key], rtol=RTOL[dtype], err_msg=key)
        assert np.all(np.isfinite(now[key])) and np.ptp(now[key]) > 0  # 16 distinct flights
