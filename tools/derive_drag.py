"""Print the reduced plant's wind-drag coefficients derived from the MuJoCo model
(fwa_mj/plants/reduced/drag.py, docs/design.md §13): python tools/derive_drag.py"""

from __future__ import annotations

from fwa_mj.config import Scenario
from fwa_mj.plants.reduced.drag import DERIVATION_AIRSPEED_MPS, DRAG_NS_PER_M, derive_drag


def main() -> None:
    D = derive_drag(Scenario())
    rows = ",\n    ".join("(" + ", ".join(f"{v:.4g}" for v in row) + ")" for row in D)
    print(f"# derived at {DERIVATION_AIRSPEED_MPS:g} m/s; rows F_x..M_z, columns u_x, u_y, u_z")
    print(f"DRAG_NS_PER_M = (\n    {rows},\n)")
    print(f"# shipped: {DRAG_NS_PER_M}")


if __name__ == "__main__":
    main()
