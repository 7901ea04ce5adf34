"""Bounded memory: ≥ 30 simulations built and run in one process keep (almost) nothing per build once
each is closed (`Simulation.close`, which works around pydrake's immortal Python systems), every method."""

import gc
import os
import unittest

import pytest

from diagrams.bench import worker_rss_mib as rss_mib
from diagrams.scenario import load_scenario
from diagrams.simulation import build_simulation

METHODS = ("hold", "quintic", "t_apf", "vp_apf", "vp_apf_plus", "diffik_qp")
ROUNDS = 5  # 30 builds
WARM_UP_ROUNDS = 1  # first builds: imports, numba's cache, Drake's one-time allocations
MAX_GROWTH_MIB_PER_BUILD = 0.5  # without close(): 2.1 (hold) to 2.5 (vp_apf, vp_apf_plus) MiB a build


def live(type_name: str) -> int:
    return sum(type(o).__name__ == type_name for o in gc.get_objects())


@unittest.skipUnless(os.path.exists("/proc/self/statm"), "RSS is read from /proc (Linux)")
class TestBoundedMemory(unittest.TestCase):
    @pytest.mark.slow
    def test_thirty_builds_keep_no_diagram_and_little_memory(self):
        rss, plants = [], []
        for _ in range(ROUNDS):
            for method in METHODS:
                sc = load_scenario("crossing")
                sc.method = method
                with build_simulation(sc) as sim:
                    sim.run(0.05)
                gc.collect()
                rss.append(rss_mib())
                plants.append(live("MultibodyPlant"))
        k = WARM_UP_ROUNDS * len(METHODS) - 1
        growth = (rss[-1] - rss[k]) / (len(rss) - 1 - k)
        print(f"\nRSS {rss[0]:.0f} -> {rss[-1]:.0f} MiB over {len(rss)} builds, {growth:.3f} MiB per build after warm-up")
        self.assertLess(growth, MAX_GROWTH_MIB_PER_BUILD)
        # No build's plant survives it (pydrake's leak kept every one: one more per build).
        self.assertLessEqual(max(plants[k:]) - plants[k], 1, plants)


if __name__ == "__main__":
    unittest.main()


class TestPydrakeRefCyclePeers(unittest.TestCase):
    """`Simulation.close` frees a diagram through pydrake's private ref-cycle peers: when pydrake
    renames or removes them, this fails (and closing would quietly free nothing)."""

    def test_a_python_system_in_a_built_diagram_has_its_peers(self):
        from pydrake.systems.framework import DiagramBuilder, LeafSystem

        from diagrams.simulation import ref_cycle_peers
        builder = DiagramBuilder()
        system = builder.AddSystem(LeafSystem())
        diagram = builder.Build()
        peers = ref_cycle_peers(system)
        self.assertIsNotNone(peers, "pydrake no longer keeps _pydrake_internal_ref_cycle_peers: see Simulation.close")
        self.assertGreater(len(peers), 0)
        del diagram

