"""Both flight presets fly the results recorded in tests/data/flight_digest.npz.

A change to the step that claims to keep the model as it is (a faster kernel layout, a
value computed once instead of per component) must keep the ISE of these flights to
rounding: float64 to 1e-10 relative, float32 to 1e-4 (XLA:CPU may order a sum or fuse a
multiply-add differently on another processor). A change that means to move the results
records the new ones with ``python -m benchmarks digest --batch 16 --duration 2 --cases
flight-rigid-law2,flight-nonholonomic-law2 --save tests/data/flight_digest.npz`` and says
why in its commit.
"""

import os

import numpy as np
import pytest

from benchmarks import digest

REFERENCE = os.path.join(os.path.dirname(__file__), "data", "flight_digest.npz")
CASES = ("flight-rigid-law2", "flight-nonholonomic-law2")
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
