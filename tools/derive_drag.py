"""Derive the reduced plant's wind-drag coefficients from the MuJoCo model
(fwa_mj/plants/reduced/drag.py, docs/design.md §13): the one place that regenerates them.

    python tools/derive_drag.py            # fly the derivation, print it beside the shipped block
    python tools/derive_drag.py --write    # rewrite the shipped block in drag.py
    python tools/derive_drag.py --grid     # the shipped model against 53 winds x 4 attitudes

It flies the MuJoCo hover, on the cascaded PID, in still air at each attitude reference of
DERIVATION_ATTITUDES_DEG and at each (wind, attitude reference) of DERIVATION_RUNS (53 short
closed-loop runs), prints the still-air body-frame wrench per attitude, every run's mean
attitude, relative air and wrench increment in its body axes and the fit's residual there,
and the fitted D, C, E, K. Rerun with --write after any change to the MuJoCo wing model, the
wing schedule or the PID's defaults (they move the flying aircraft's beat-mean map); the slow
test tests/test_wind.py::test_shipped_drag_is_what_the_model_gives fails until then.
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
    DERIVATION_RUNS,
    DRAG,
    Derivation,
    DragModel,
    body_frame_increment,
    body_wrench,
    derivation,
    drag_terms,
    flying_wrench,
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
    pitches = ", ".join(f"{p:g}" for p in d.attitudes_deg[:, 1])
    return ("# BEGIN derived: python tools/derive_drag.py --write (default model, flat plate, "
            "5.5 Hz,\n# 30 deg stroke, flown by the cascaded PID) from "
            f"{len(d.winds_W)} runs (DERIVATION_RUNS) at pitch\n"
            f"# references {pitches} deg, in the body frame; 4 significant digits, |x| < 1e-6 "
            "written as 0\n")


def rounded(model: DragModel) -> DragModel:
    """The model as the shipped block stores it (4 significant digits, tiny entries 0)."""
    def r(a: _Rows) -> _Rows:
        return tuple((float(_fmt(x[0])), float(_fmt(x[1])), float(_fmt(x[2]))) for x in a)
    return DragModel(linear=r(model.linear), quadratic=r(model.quadratic),
                     cubic=r(model.cubic),
                     cross_xz=tuple(float(_fmt(x)) for x in model.cross_xz))


#: the attitude references (roll, pitch, yaw), deg, of the --grid check: two the derivation
#: never flew (5 deg nose-up, 10 deg nose-down, 10 deg rolled right) and the level one
GRID_ATTITUDES_DEG: tuple[tuple[float, float, float], ...] = (
    (0.0, -5.0, 0.0), (0.0, 0.0, 0.0), (0.0, 10.0, 0.0), (10.0, 0.0, 0.0))


def grid_winds() -> list[tuple[float, float, float]]:
    """The 53 winds of docs/design.md §13's check (m/s, world): along each axis both ways at 1,
    1.5, 2, 2.5, 3 and 4 m/s (+x, from behind, only to 2 m/s), and at 1.5, 2 and 3 m/s on the
    x-z, x-y and y-z diagonals (not the +x +z one at 3 m/s)."""
    out: list[tuple[float, float, float]] = []
    for s in (1.0, 1.5, 2.0, 2.5, 3.0, 4.0):
        out += [(-s, 0.0, 0.0), (0.0, s, 0.0), (0.0, -s, 0.0), (0.0, 0.0, s), (0.0, 0.0, -s)]
        if s <= 2.0:
            out.append((s, 0.0, 0.0))
    for s in (1.5, 2.0, 3.0):
        c = s / 2.0 ** 0.5
        out += [(-c, 0.0, c), (-c, 0.0, -c), (-c, c, 0.0), (0.0, c, c), (0.0, c, -c),
                (c, 0.0, -c)]
        if s < 3.0:
            out.append((c, 0.0, c))
    return out


def model_error(still_B: np.ndarray, run: tuple[np.ndarray, np.ndarray],
                wind: np.ndarray) -> tuple[float, float]:
    """The shipped model's error at one flown run: (force along the wind, model - flown, % of
    the flown; the largest moment error, N m), both in the run's mean body axes."""
    D, C, E, K = DRAG.arrays()
    u, dW = body_frame_increment(still_B, run, wind)
    model = np.hstack([D, C, E, K[:, None]]) @ drag_terms(u)
    e = run[1].T @ (wind / np.linalg.norm(wind))
    along = 100.0 * float((model[0:3] - dW[0:3]) @ e / abs(dW[0:3] @ e))
    return along, float(np.abs(model[3:6] - dW[3:6]).max())


def check_grid() -> int:
    """Fly every grid wind at every grid attitude, print the shipped model's error there
    (:func:`model_error`), marking the runs it was fitted on and the hovers that do not hold,
    and the worst errors of the fitted and of the held-out runs."""
    sc = Scenario()
    fitted = {(tuple(round(x, 6) for x in w), a) for w, a in DERIVATION_RUNS}
    still = np.mean([body_wrench(flying_wrench(sc, np.zeros(3), a))
                     for a in dict.fromkeys(a for _, a in DERIVATION_RUNS)], axis=0)
    worst = {True: [0.0, 0.0], False: [0.0, 0.0]}
    print("# attitude ref deg | wind_W m/s | fitted | mean pitch, roll deg | force along the "
          "wind: model - flown, % | max |M error| N m")
    for a in GRID_ATTITUDES_DEG:
        for w in grid_winds():
            wind = np.asarray(w, dtype=float)
            try:
                run = flying_wrench(sc, wind, a)
            except RuntimeError:
                print(f"  {list(a)} | {np.array2string(wind, precision=2)} | does not hold")
                continue
            along, m_err = model_error(still, run, wind)
            roll, pitch, _ = np.degrees(quat_to_euler(rotmat_to_quat(run[1])))
            key = (tuple(round(x, 6) for x in w), a) in fitted
            worst[key] = [max(worst[key][0], abs(along)), max(worst[key][1], m_err)]
            print(f"  {list(a)} | {np.array2string(wind, precision=2)} | "
                  f"{'fit' if key else '   '} | {pitch:+5.1f}, {roll:+5.1f} | {along:+6.1f} | "
                  f"{m_err:.3f}")
    for key, name in ((True, "fitted"), (False, "held out")):
        print(f"# {name}: worst along-wind {worst[key][0]:.1f} %, worst moment "
              f"{worst[key][1]:.3f} N m")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="rewrite the block in drag.py")
    ap.add_argument("--grid", action="store_true",
                    help="check the shipped model against 53 winds x 4 attitudes instead")
    args = ap.parse_args(argv)
    if args.grid:
        return check_grid()
    d = derivation(Scenario())
    model = d.model
    D, C, E, K = model.arrays()
    print(provenance(d), end="")
    print("# still air, body frame (F N, M N m) per attitude reference deg:")
    for a, W0 in zip(d.attitudes_deg, d.still_B, strict=True):
        print(f"#   {a.tolist()} | {np.array2string(W0, precision=4, suppress_small=True)}")
    print(f"#   spread (max - min): "
          f"{np.array2string(np.ptp(d.still_B, axis=0), precision=4, suppress_small=True)}")
    print("# runs: attitude ref deg | wind_W m/s | mean pitch deg | u_B m/s | W(u) - W(0): "
          "F N, M N m | fit - W")
    for a, w, R, u, dW in zip(d.attitude_ref_deg, d.winds_W, d.R_WB, d.u_B, d.dW_B,
                              strict=True):
        fit = np.hstack([D, C, E, K[:, None]]) @ drag_terms(u)
        pitch = np.degrees(quat_to_euler(rotmat_to_quat(R)))[1]
        print(f"#   {a.tolist()} | {np.array2string(w, precision=2)} | {pitch:+5.1f} | "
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
