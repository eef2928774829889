#!/usr/bin/env python3
"""Draw docs/img/architecture.svg, the README's architecture picture, from the lists below.

    python tools/architecture.py                 # rewrite docs/img/architecture.svg
    python tools/architecture.py --out a.png     # any format matplotlib writes

The picture is data: BOXES (where each part of the package sits, and which modules it is) and
ARROWS (what flows between them). Edit them when the layout changes, then run this (needs the
figures extra, matplotlib). The SVG is written without a date, so it changes only when the
picture does.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "img" / "architecture.svg"

#: name: (x, y, width, height, title, modules, colour) in figure units (0..16 x 0..9)
BOXES: dict[str, tuple[float, float, float, float, str, str, str]] = {
    "cli": (0.3, 7.6, 15.4, 1.1, "command line  fwa_mj/cli/",
            "run · compare · sweep · trim · report · export · view · validate · list · schema",
            "#e8e8e8"),
    "scenario": (0.3, 5.2, 3.4, 1.9, "scenario", "YAML → scenario.py\nconfig.py, schema.py\n"
                 "(checked once)", "#fff2cc"),
    "reference": (4.3, 5.6, 2.6, 1.3, "reference", "references.py\np_ref, v_ref, a_ref",
                  "#fff2cc"),
    "controller": (7.5, 5.6, 3.4, 1.3, "controller", "control/: ladrc_mpc, pid,\ncustom "
                   "(yours)", "#dae8fc"),
    "estimator": (11.5, 5.6, 4.2, 1.3, "estimator", "estimators/: truth,\ncomplementary, kf",
                  "#dae8fc"),
    "plant": (7.5, 2.7, 3.4, 2.2, "plant", "plants/reduced/\nplants/mujoco/: MJCF model,\n"
              "blade-element aero,\nactuation: wrench | flapping", "#d5e8d4"),
    "sensors": (11.5, 3.1, 4.2, 1.4, "sensors and wind", "sensors.py, imu.py, wind.py\n"
                "noise, faults, latency", "#d5e8d4"),
    "loop": (4.3, 3.1, 2.6, 1.8, "runner", "sim.py\nsimulate() →\nRunResult", "#f8cecc"),
    "outputs": (0.3, 0.3, 10.6, 1.6, "a run's files  jobs.py, outputs.py (staged, atomic)",
                ".metrics.json (metrics.py) · .manifest.json (manifest.py) · "
                ".rrd (record/, Rerun) · .histories.parquet (histories_table.py)",
                "#e1d5e7"),
    "envs": (11.5, 0.3, 4.2, 1.6, "Gymnasium", "envs/: sim.ClosedLoop with\na policy in "
             "the\ncontroller's place", "#e1d5e7"),
    "registry": (0.3, 2.7, 3.4, 2.2, "registry", "registry.py: plants,\ncontrollers, "
                 "estimators\n(built-in or an\ninstalled package's)", "#f5f5f5"),
}

#: (from, to, label, (from side, to side)): sides are n, s, e, w of the box
ARROWS: tuple[tuple[str, str, str, tuple[str, str]], ...] = (
    ("cli", "scenario", "file, --set", ("sw", "n")),
    ("scenario", "registry", "kinds", ("s", "n")),
    ("registry", "loop", "builds", ("e", "w")),
    ("loop", "plant", "steps", ("e", "w")),
    ("reference", "controller", "reference", ("e", "w")),
    ("estimator", "controller", "measurement", ("w", "e")),
    ("controller", "plant", "Command: F_B, M_B\n(or actuator settings)", ("s", "n")),
    ("plant", "sensors", "true state", ("e", "w")),
    ("sensors", "estimator", "readings", ("n", "s")),
    ("loop", "outputs", "RunResult", ("s", "n")),
    ("loop", "reference", "t", ("n", "s")),
)


def _side(box: tuple[float, float, float, float, str, str, str], side: str
          ) -> tuple[float, float]:
    x, y, w, h = box[:4]
    return {"n": (x + w / 2, y + h), "s": (x + w / 2, y), "e": (x + w, y + h / 2),
            "w": (x, y + h / 2), "sw": (x + 1.7, y)}[side]


def draw(out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

    fig, ax = plt.subplots(figsize=(16, 9))
    ax.set_xlim(0, 16)
    ax.set_ylim(0, 9)
    ax.axis("off")
    for x, y, w, h, title, modules, colour in BOXES.values():
        ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.02,rounding_size=0.12",
                                    facecolor=colour, edgecolor="#555555", linewidth=1.2))
        ax.text(x + w / 2, y + h - 0.22, title, ha="center", va="top", fontsize=12,
                weight="bold")
        ax.text(x + w / 2, y + h - 0.62, modules, ha="center", va="top", fontsize=9.5,
                family="monospace", linespacing=1.35)
    for a, b, label, (sa, sb) in ARROWS:
        p, q = _side(BOXES[a], sa), _side(BOXES[b], sb)
        ax.add_patch(FancyArrowPatch(p, q, arrowstyle="-|>", mutation_scale=16, linewidth=1.4,
                                     color="#333333", shrinkA=2, shrinkB=2))
        ax.text((p[0] + q[0]) / 2 + 0.08, (p[1] + q[1]) / 2 + 0.08, label, fontsize=9,
                color="#333333", ha="left", va="bottom", style="italic")
    ax.text(13.6, 2.35, "one control period:\nreference → controller → plant\n(its physics "
            "steps inside) → sensors\n→ estimator → controller", ha="center", va="center",
            fontsize=10, color="#444444")
    fig.tight_layout()
    fig.savefig(out, metadata={"Date": None} if out.suffix == ".svg" else None)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()
    draw(args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
