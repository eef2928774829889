"""Derive the reduced plant's wind-drag coefficients from the MuJoCo model
(fwa_mj/plants/reduced/drag.py, docs/design.md §13): the one place that regenerates them.

    python tools/derive_drag.py            # fly the derivation, print it beside the shipped block
    python tools/derive_drag.py --write    # rewrite the shipped block in drag.py
    python tools/derive_drag.py --grid     # the shipped model against 53 flown winds

It flies the MuJoCo hover in still air and in each wind of DERIVATION_WINDS_MPS (17 short
closed-loop runs), prints every run's relative air and wrench increment in the hover frame and
the fit's residual there, and the fitted D, C, E, K. Rerun with --write after any change to
the MuJoCo wing model, the wing schedule or the default controller (they move the flying
aircraft's beat-mean map); the slow test
tests/test_wind.py::test_shipped_drag_is_what_the_model_gives fails until then.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

from fwa_mj.config import Scenario
from fwa_mj.plants.reduced import drag as drag_module
from fwa_mj.plants.reduced.drag import (
    DERIVATION_WINDS_MPS,
    DRAG,
    Derivation,
    DragModel,
    derivation,
    drag_terms,
    flying_wrench,
    hover_frame_wrench,
)
from fwa_mj.rotations import quat_to_euler, rotmat_to_quat

_BLOCK = re.compile(r"# BEGIN derived[^\n]*\n(?:#[^\n]*\n)*DRAG = DragModel\(.*?\n\)\n"
                    r"# END derived", re.S)

_Rows = tuple[tuple[float, float, float], ...]


def _fmt(v: float) -> str:
    return "0.0" if abs(v) < 1e-6 else f"{v:.4g}"


def render(model: DragModel) -> str:
    """The ``DRAG = DragModel(...)`` source of the shipped block."""
    def rows(a: _Rows) -> str:
        return "".join(f"        ({', '.join(_fmt(x) for x in r)}),\n" for r in a)
    k = ", ".join(_fmt(x) for x in model.cross_xz)
    return (f"DRAG = DragModel(\n    linear=(\n{rows(model.linear)}    ),\n"
            f"    quadratic=(\n{rows(model.quadratic)}    ),\n"
            f"    cubic=(\n{rows(model.cubic)}    ),\n"
            f"    cross_xz=({k}),\n)\n")


def provenance(d: Derivation) -> str:
    """The comment lines that open the shipped block: how it was made."""
    roll, pitch, _ = np.degrees(quat_to_euler(rotmat_to_quat(d.hover_R_WB)))
    return ("# BEGIN derived: python tools/derive_drag.py --write (default model, flat plate, "
            "5.5 Hz,\n# 30 deg stroke, the article controller) from "
            f"{len(d.winds_W)} winds (DERIVATION_WINDS_MPS) in the\n"
            f"# hover frame of the MuJoCo hover at pitch {pitch:.2f} deg, roll {roll:.2f} deg "
            "in still air; 4\n# significant digits, |x| < 1e-6 written as 0\n")


def rounded(model: DragModel) -> DragModel:
    """The model as the shipped block stores it (4 significant digits, tiny entries 0)."""
    def r(a: _Rows) -> _Rows:
        return tuple((float(_fmt(x[0])), float(_fmt(x[1])), float(_fmt(x[2]))) for x in a)
    return DragModel(linear=r(model.linear), quadratic=r(model.quadratic),
                     cubic=r(model.cubic),
                     cross_xz=tuple(float(_fmt(x)) for x in model.cross_xz))


def grid_winds() -> list[tuple[float, float, float]]:
    """The 53 winds of docs/design.md §13's check (m/s, world): along each axis both ways at 1,
    1.5, 2, 2.5, 3 and 4 m/s (+x, from behind, only to 2 m/s: beyond, the hover does not
    hold), and at 1.5, 2 and 3 m/s on the x-z, x-y and y-z diagonals (not the +x +z one)."""
    out: list[tuple[float, float, float]] = []
    for s in (1.0, 1.5, 2.0, 2.5, 3.0, 4.0):
        out += [(-s, 0.0, 0.0), (0.0, s, 0.0), (0.0, -s, 0.0), (0.0, 0.0, s), (0.0, 0.0, -s)]
        if s <= 2.0:
            out.append((s, 0.0, 0.0))
    for s in (1.5, 2.0, 3.0):
        c = s / 2.0 ** 0.5
        out += [(-c, 0.0, c), (-c, 0.0, -c), (-c, c, 0.0), (0.0, c, c), (0.0, c, -c),
                (c, 0.0, -c)]
        if s < 3.0:  # at 3 m/s from behind and below the hover does not hold
            out.append((c, 0.0, c))
    return out


def check_grid() -> int:
    """Fly every grid wind, print the shipped model's error there (force along the wind, %,
    and the largest moment error, N m), marking the winds it was fitted on."""
    sc = Scenario()
    D, C, E, K = DRAG.arrays()
    still = flying_wrench(sc, np.zeros(3))
    fitted = {tuple(round(x, 6) for x in w) for w in DERIVATION_WINDS_MPS}
    worst = {True: [0.0, 0.0], False: [0.0, 0.0]}
    print("# wind_W m/s | fitted | force along the wind: model - flown, % | max |M error| N m")
    for w in grid_winds():
        wind = np.asarray(w, dtype=float)
        u, dW = hover_frame_wrench(still, flying_wrench(sc, wind), wind)
        model = np.hstack([D, C, E, K[:, None]]) @ drag_terms(u)
        e = wind / np.linalg.norm(wind)
        along = 100.0 * float((model[0:3] - dW[0:3]) @ e / abs(dW[0:3] @ e))
        m_err = float(np.abs(model[3:6] - dW[3:6]).max())
        key = tuple(round(x, 6) for x in w) in fitted
        worst[key] = [max(worst[key][0], abs(along)), max(worst[key][1], m_err)]
        print(f"  {np.array2string(wind, precision=2)} | {'fit' if key else '   '} | "
              f"{along:+6.1f} | {m_err:.3f}")
    for key, name in ((True, "fitted"), (False, "held out")):
        print(f"# {name}: worst along-wind {worst[key][0]:.1f} %, worst moment "
              f"{worst[key][1]:.3f} N m")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="rewrite the block in drag.py")
    ap.add_argument("--grid", action="store_true",
                    help="check the shipped model against 53 flown winds instead")
    args = ap.parse_args(argv)
    if args.grid:
        return check_grid()
    d = derivation(Scenario())
    model = d.model
    D, C, E, K = model.arrays()
    print(provenance(d), end="")
    print("# runs: wind_W m/s | u in the hover frame m/s | W(u) - W(0): F N, M N m | fit - W")
    for w, u, dW in zip(d.winds_W, d.u_H, d.dW_H, strict=True):
        fit = np.hstack([D, C, E, K[:, None]]) @ drag_terms(u)
        print(f"#   {np.array2string(w, precision=2)} | "
              f"{np.array2string(u, precision=3, suppress_small=True)} | "
              f"{np.array2string(dW, precision=4, suppress_small=True)} | "
              f"{np.array2string(fit - dW, precision=4, suppress_small=True)}")
    print(render(model), end="")
    change = max(float(np.abs(a - b).max())
                 for a, b in zip(rounded(model).arrays(), DRAG.arrays(), strict=True))
    print(f"# largest change from the shipped block: {change:.3g}")
    if not args.write:
        return 0
    path = Path(drag_module.__file__)
    text = path.read_text()
    new, n = _BLOCK.subn(lambda m: provenance(d) + render(model) + "# END derived", text)
    if n != 1:
        print(f"{path}: expected one '# BEGIN derived' ... '# END derived' block, found {n}",
              file=sys.stderr)
        return 2
    path.write_text(new)
    print(f"# wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
