"""How the CAVs read a plan's t_min rows (`scene.world.t_min_table`): the compiled table equals its numpy reference."""

from __future__ import annotations

import numpy as np

from coopcli.scene.world import t_min_table, t_min_table_numpy


def test_compiled_t_min_table_equals_the_numpy_reference():
    rng = np.random.default_rng(3)
    for n_rows in (0, 1, 5, 40, 40, 40):
        n, n_z = 6, 4
        vehicle = rng.integers(0, n, n_rows).astype(np.intp)
        zone = rng.integers(0, n_z, n_rows).astype(np.intp)
        t_min = rng.choice([-np.inf, np.inf, 0.0, -0.0, 1.5, 3.25, 7.0], n_rows)  # repeats: the latest row wins
        got, ref = t_min_table(vehicle, zone, t_min, n, n_z), t_min_table_numpy(vehicle, zone, t_min, n, n_z)
        assert got.dtype == ref.dtype and got.shape == ref.shape == (n, n_z)
        assert np.array_equal(got, ref) and np.array_equal(np.signbit(got), np.signbit(ref))
        if n_rows == 40:
            assert np.isfinite(ref).sum() >= 5  # rows were read, not only -inf
