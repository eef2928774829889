"""Pitch balance of the flapping airframe (docs/design.md §12, "Pitch balance"): the beat-mean
pitching moment about the centre of mass over airspeed and flap frequency at zero elevator, the
cruise trim, the wing shift that zeroes its pitching moment, and the static stability.

    python tools/pitch_balance.py                      # flapping_cruise's airframe at 5 m/s
    python tools/pitch_balance.py SCENARIO --speed 4.5

The rule (fwa_mj/plants/mujoco/analysis/balance.py): the beat-mean pitching moment is zero at
the cruise trim with zero elevator. The shipped models/ornithopter.xml places its wings by it;
this tool recomputes the shift (about 0 for a balanced airframe).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: the table's rows and columns
SPEEDS_MPS = (0.0, 2.0, 4.0, 4.5, 5.0, 6.0, 8.0)
FREQUENCIES_HZ = (3.0, 4.5, 5.5, 7.0, 9.0)
AMPLITUDES_DEG = (30.0, 45.0)


def main(argv: list[str] | None = None) -> int:
    from fwa_mj import load_scenario
    from fwa_mj.plants.mujoco.analysis.balance import pitch_balance, pitch_moment_table
    from fwa_mj.plants.mujoco.analysis.tunnel import load_or_build

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios/flapping_cruise.yaml"))
    ap.add_argument("--speed", type=float, default=None, help="cruise airspeed, m/s")
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario, {"plant.mujoco.actuation": "flapping"})
    wmap = load_or_build(sc)
    print(f"beat-mean whole-aircraft M_y (N m, > 0 nose-down) / F_z (N), zero elevator and "
          f"rudder, body level; map {wmap.key[:12]}")
    for A in AMPLITUDES_DEG:
        tab = pitch_moment_table(wmap, SPEEDS_MPS, FREQUENCIES_HZ, math.radians(A))
        print(f"\n  A = {A:g} deg   " + "".join(f"{f:>14g} Hz" for f in FREQUENCIES_HZ))
        for V, row in zip(SPEEDS_MPS, tab, strict=True):
            print(f"  V = {V:>4g} m/s " + "".join(f"{r[2]:>+9.3f} /{r[1]:>5.2f}" for r in row))
    b = pitch_balance(sc, args.speed)
    u = b.settings
    print(f"\ncruise trim at {b.airspeed_mps:g} m/s (F_z = m g, F_x = 0, tail centred): "
          f"f = {u[0]:.3f} Hz, A = {math.degrees(u[1]):.2f} deg")
    print(f"  held beat: F_x {b.wrench[0]:+.3f} N, F_z {b.wrench[2]:+.3f} N (wings "
          f"{b.wing_Fz_N:.3f}), M_y {b.pitch_moment_Nm:+.4f} N m")
    print(f"  wing shift that zeroes M_y: dx = M_y / F_z,wings = {1e3 * b.shift_m:+.2f} mm "
          f"(forward positive)")
    print(f"  static stability: dM_y/dalpha {b.dMy_dalpha:+.3f} N m/rad, dF_z/dalpha "
          f"{b.dFz_dalpha:+.2f} N/rad: neutral point {1e3 * b.static_margin_m:.1f} mm behind "
          f"the com ({'stable' if b.stable else 'UNSTABLE'})")
    from fwa_mj.config import HelixRef, resolved_aircraft
    from fwa_mj.plants.mujoco.actuation.flapping import FlappingActuation
    from fwa_mj.plants.mujoco.analysis.balance import moment_authority

    ac = resolved_aircraft(sc)
    lo, hi = FlappingActuation(sc, None).bounds()
    V = b.airspeed_mps
    ref = sc.reference
    bank = 0.0
    if isinstance(ref, HelixRef):  # the coordinated bank of the path: atan(V^2 / (g r))
        bank = math.atan((ref.radius_m * ref.omega_radps) ** 2 / (ac.gravity_mps2 * ref.radius_m))
    auth = moment_authority(wmap, V, ac.mass_kg * ac.gravity_mps2, lo, hi, bank_rad=bank)
    print(f"  allocator authority at the trim (bank {math.degrees(bank):.1f} deg): roll "
          f"{auth[0]:.3f}, pitch {auth[1]:.3f}, yaw {auth[2]:.3f} N m: the scenario's "
          f"plant.limits.moment_Nm; it has {list(sc.plant.limits.moment_Nm)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
