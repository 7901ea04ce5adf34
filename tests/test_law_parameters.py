"""Every law block's parameters over their whole legal range, edges included, through `run_sim.main()`:
a value the validation accepts runs to the end with finite metrics; one it refuses is a one-line
error with exit 2. Never a traceback (the plain pseudo-inverse, `damping: 0`, once ended in a
ZeroDivisionError inside the compiled update); and the parameter records cross into compiled code
field by field."""

import dataclasses
import json
import math
import tempfile
import unittest
from pathlib import Path

import numpy as np
import pytest

from systems.apf_params import TApfParams, VpApfParams, VpApfPlusParams
from systems.kernels import layout
from systems.kernels.linalg import add_damped_pinv
from tests.in_process import run_main
from tests.reference import damped_pinv_apply

CROSSING = Path(__file__).resolve().parent.parent / "models" / "scenarios" / "crossing.yaml"
BLOCKS = {"t_apf": TApfParams, "vp_apf": VpApfParams, "vp_apf_plus": VpApfPlusParams}


class TestRecords(unittest.TestCase):
    def test_each_record_reads_back_field_by_field(self):
        # Distinct values in every field: a reader that swaps two slots fails.
        for record, read in ((layout.TApfRecord, layout.read_t_apf), (layout.VpApfRecord, layout.read_vp_apf),
                             (layout.VpApfPlusRecord, layout.read_vp_apf_plus)):
            values = record(*(0.5 + i for i in range(len(record._fields))))
            got = read(np.array(values, dtype=float))
            self.assertEqual(tuple(got), tuple(values), record.__name__)
            self.assertEqual(got.zeta, 0.5)

    def test_vp_apf_plus_record_starts_with_vp_apfs(self):
        n = len(layout.VpApfRecord._fields)
        self.assertEqual(layout.VpApfPlusRecord._fields[:n], layout.VpApfRecord._fields)


class TestPlainPseudoInverse(unittest.TestCase):
    def test_zero_damping_is_the_pseudo_inverse_also_where_J_is_singular(self):
        rng = np.random.default_rng(2)
        cases = [rng.normal(size=(3, 6)),                                   # full rank: Cholesky
                 np.zeros((3, 6)),                                          # a witness no joint moves
                 np.outer(rng.normal(size=3), rng.normal(size=6)),          # rank 1
                 np.c_[rng.normal(size=(3, 2)), np.zeros((3, 4))]]          # two joints move it
        for J in cases:
            v = rng.normal(size=3)
            qd = np.zeros(6)
            add_damped_pinv(qd, J, v, 0.0)
            self.assertTrue(np.all(np.isfinite(qd)))
            np.testing.assert_allclose(qd, damped_pinv_apply(J, v, 0.0), rtol=1e-7, atol=1e-9)


def _edges(params_cls, f) -> list:
    """The edges of field f's legal range (and the refused values just outside it)."""
    default = getattr(params_cls(), f.name)
    if isinstance(default, bool) or not isinstance(default, (int, float)):
        return []
    if isinstance(default, int):
        return [0, 1, 10**6]
    return [0.0, 1e-12, 1e12, -1e-12] + ([math.inf] if f.name in ("goal_factor_cap", "pair_band") else [])


@pytest.mark.slow
class TestEveryParameterEdge(unittest.TestCase):
    def test_every_value_runs_or_is_refused_in_one_line(self):
        results = []
        with tempfile.TemporaryDirectory() as tmp:
            for block, cls in BLOCKS.items():
                for f in dataclasses.fields(cls):
                    for value in _edges(cls, f):
                        path = Path(tmp) / "edge.yaml"
                        # The crossing task with d raised so that the arms repel from the first update.
                        text = CROSSING.read_text().replace("safety_distance: 0.1", "safety_distance: 0.25")
                        path.write_text(text + f"\n{block}:\n  {f.name}: {json.dumps(value) if math.isfinite(value) else '.inf'}\n")
                        with self.subTest(block=block, field=f.name, value=value):
                            rc, out, err = run_main("run", "--scenario-file", str(path), "--method", block,
                                                    "--duration", "0.1", "--format", "json")
                            results.append((block, f.name, value, rc))
                            if rc == 0:
                                metrics = json.loads(out)
                                self.assertTrue(math.isfinite(metrics["min_distance_m"]), metrics)
                            else:
                                self.assertEqual(rc, 2, err)
                                self.assertEqual(len(err.strip().splitlines()), 1, err)
                                self.assertIn(f"{block}.{f.name}", err)
        self.assertGreater(sum(rc == 0 for *_, rc in results), 60)


if __name__ == "__main__":
    unittest.main()
