"""Algorithm 1's compiled draw (`systems/kernels/disturbance.py`) against NumPy's generator, bit for bit."""

import unittest

import numpy as np
from numba.np.random._constants import ziggurat_nor_r

from systems.kernels import disturbance as kernels_random


class TestSeededNormal(unittest.TestCase):

    def test_equals_numpys_default_rng_bit_for_bit(self):
        # Seeds of one and two 32-bit words up to the scenario's bound (2**63), steps of one and two
        # words, both arms: entropy of 3 to 5 words (SeedSequence mixes the words past its pool of
        # four separately).
        cases = [(seed, step, arm) for seed in (0, 1, 7, 2**32 - 1, 2**40 + 5, 2**63 - 1)
                 for step in (*range(500), 2**33 + 17, 2**62 + 3) for arm in (0, 1)]
        tail = 0
        for seed, step, arm in cases:
            expected = np.random.default_rng((seed, step, arm)).normal(size=3)
            tail += int(np.any(np.abs(expected) > ziggurat_nor_r))
            np.testing.assert_array_equal(kernels_random.seeded_normal3(seed, step, arm), expected,
                                          err_msg=f"(seed, step, arm) = {(seed, step, arm)}")
        self.assertGreater(tail, 0, "no draw reached the ziggurat's tail: widen the cases")

    def test_disturbance_is_algorithm_1s_draw_on_the_stalled_arms_first_three_joints(self):
        joints = np.array([[0, 1, 2], [6, 7, 8]], dtype=np.int64)
        for stalled in (0, 1, 2, 3):
            u = kernels_random.disturbance(3, 812, stalled, joints, 12, 0.25)
            expected = np.zeros(12)
            for k in range(2):
                if stalled >> k & 1:
                    w = np.random.default_rng((3, 812, k)).normal(size=3)
                    expected[joints[k]] = 0.25 * w / np.linalg.norm(w)
            np.testing.assert_array_equal(u, expected)
            self.assertAlmostEqual(float(np.linalg.norm(u)), 0.25 * bin(stalled).count("1") ** 0.5, places=12)


if __name__ == "__main__":
    unittest.main()
