"""Four adapted joints from eight muscles beside the paper's one joint from one: a 90 s run of
each, best of five.

The multi-joint run is ``paper-aan-s2`` with a ``[[aan]]`` table on every joint, each fed by an
agonist–antagonist pair (direction-aware) of a synthetic subject's eight muscles; the
single-joint run is ``paper-aan-s2`` itself. Reports the closed loop alone (the Rust
``Simulation.advance``: eight sEMG pipelines and four fuzzy systems a tick instead of one and
one) and the whole ``simulate`` call (also building the scenario, synthesising the sEMG and the
metrics).

Run: ``python benchmarks/multi_joint.py``. Results go in benchmarks/RESULTS.md.
"""

from __future__ import annotations

import time

from aanexo import assemble, sim
from aanexo.scenario import Scenario, to_toml

PAIRS = [
    (1, "subscapularis", "infraspinatus"),
    (2, "deltoid_middle", "latissimus"),
    (3, "deltoid_anterior", "deltoid_posterior"),
    (4, "biceps", "triceps"),
]


def four_joints() -> Scenario:
    base = Scenario.load("paper-aan-s2")
    raw = dict(base.raw)
    raw["aan"] = [
        {
            **base.raw["aan"],
            "joint": j,
            "combine": "direction",
            "agonist": [ag],
            "antagonist": [an],
        }
        for j, ag, an in PAIRS
    ]
    raw["emg"] = {**base.raw["emg"], "muscles": [m for _, a, b in PAIRS for m in (a, b)]}
    raw["scenario"] = {**base.raw["scenario"], "name": "four-joints-eight-muscles"}
    return Scenario.from_text(to_toml(raw), "four-joints.toml")


def best(sc: Scenario, rounds: int = 5) -> tuple[float, float]:
    """(best loop time, best simulate time), s."""
    loop, whole = [], []
    for _ in range(rounds):
        b = assemble.build(sc)
        t1 = time.perf_counter()
        b.simulation.advance(b.simulation.ticks)
        loop.append(time.perf_counter() - t1)
        t2 = time.perf_counter()
        sim.simulate(sc)
        whole.append(time.perf_counter() - t2)
    return min(loop), min(whole)


def main() -> None:
    one = Scenario.load("paper-aan-s2")
    four = four_joints()
    r = sim.simulate(four)
    assert r.adapted_joints == [0, 1, 2, 3] and assemble.build(four).emg.shape[1] == 8
    l1, w1 = best(one)
    l4, w4 = best(four)
    print("90 s at 1 kHz, best of 5")
    print(f"one joint, one channel:     loop {l1:.3f} s   simulate {w1:.3f} s")
    print(f"four joints, eight channels: loop {l4:.3f} s   simulate {w4:.3f} s")
    print(f"ratio: loop {l4 / l1:.2f}x, simulate {w4 / w1:.2f}x (target: under 1.5x)")


if __name__ == "__main__":
    main()
