"""The arm the identification is shown and tested on: not the prior, as a real arm in the
exoskeleton is not (docs/identification.md, "How well it works").

>>> arm = example_arm()
>>> round(float(arm.masses.sum() - aanexo.Model.paper().masses.sum()), 3)
3.5
"""

from __future__ import annotations

import tomllib

import aanexo
from aanexo.scenario import to_toml

#: Per joint: viscous (N·m·s/rad) and Coulomb (N·m) friction, and the armature (kg·m²).
VISCOUS = (0.15, 0.12, 0.10, 0.08)
COULOMB = (0.30, 0.25, 0.20, 0.15)
ARMATURE = 0.004


def example_arm() -> aanexo.Model:
    """The paper's exoskeleton made physical (Table 2's inertias + 0.004 kg·m² on the diagonal:
    links 1 and 4 break the triangle inequality as stated), carrying a person's upper arm (2 kg
    on link 3) and forearm with hand (1.5 kg on link 4, docs/guide.md's anthropometry), with
    :data:`VISCOUS` and :data:`COULOMB` friction and :data:`ARMATURE` on every joint."""
    data = tomllib.loads(aanexo.Model.paper().to_toml_string())
    for k, link in enumerate(data["links"]):
        for key in ("ixx", "iyy", "izz"):
            link["inertia"][key] += 0.004
        link["friction"] = {"viscous": VISCOUS[k], "coulomb": COULOMB[k]}
        link["armature"] = ARMATURE
    m = aanexo.Model(to_toml(data), "toml")
    # 0-based links: 2 is the upper arm, 3 the forearm (frames at the elbow and the wrist).
    return m.with_point_mass(3, 1.5, [0.169, 0.0, 0.0]).with_point_mass(2, 2.0, [0.233, 0.0, 0.0])
