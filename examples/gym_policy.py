"""Train a policy on the Gymnasium environment, then validate it with `fwa-mj run`.

Nothing heavy: the "training" is behaviour cloning by least squares. The rig's cascaded PID is
flown through ``fwa_mj/Scenario-v1`` on the article's helix for a few short episodes (one
seed of the sensor noise each; attitude and rate noise excite the attitude loop, which a
clean helix never moves; the PID holds a constant attitude, since a body-frame force that
follows a turning heading is not linear in the reading), the (reading, action) pairs
where the PID is off its limits are kept, and a linear policy

    a = clip(W f(reading), -1, 1),   f = [p_ref - p, v_ref - v, euler, omega_B, 1]   (13,)

is fitted to them (W is 6 x 13; a is the environment's normalised body wrench, see
``fwa_mj.envs.flight``; the regressors are read from the reading the environment's info
carries, the controller's own Measurement, so the policy flies as a controller unchanged).
The fitted policy is then flown like any user's controller: the
class :class:`PolicyController` below implements the controller protocol, and the script
writes a scenario naming it,

    controller:
      kind: custom
      entry: "gym_policy.py:PolicyController"   # relative to the scenario file
      params: {weights: [[...13 numbers...], ... 6 rows]}

and flies that scenario with ``fwa-mj run`` on the reduced and the MuJoCo plant, so the policy
is judged by the rig's own metrics, divergence checks and recordings, not by its training
reward. ``examples/gym_policy.yaml`` is such a scenario, fitted by this script
(``python examples/gym_policy.py --scenario examples/gym_policy.yaml``); fly it with
``fwa-mj run examples/gym_policy.yaml --allow-code`` (it names this file's code).

Needs the gym extra: ``pip install -e ".[gym]"`` (flying the written scenario does not).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fwa_mj.control.base import Command, ControllerContext, Measurement, Reference
from fwa_mj.metrics import SATURATION_TOL  # an action this close to +-1 counts as clipped

Array = NDArray[np.float64]

N_FEATURES, N_ACTIONS = 13, 6
#: sensor noise of the demonstration episodes (one sigma): what excites the regressors
DEMO_NOISE = {"position_m": 0.002, "attitude_rad": 0.01, "body_rate_radps": 0.05}


def features(meas: Measurement, ref: Reference) -> Array:
    """(13,) regressors of what a controller gets (NaN where a reading is missing)."""
    return np.concatenate([ref.p_W - meas.p_W, ref.v_W - meas.v_W, meas.euler, meas.omega_B,
                           [1.0]])


class PolicyController:
    """A fitted linear policy behind the controller protocol: Class(params, context)."""

    def __init__(self, params: dict[str, Any], ctx: ControllerContext):
        unknown = set(params) - {"weights"}
        if unknown:
            raise ValueError(f"PolicyController: unknown params {sorted(unknown)}")
        W = np.asarray(params.get("weights", []), dtype=float)
        if W.shape != (N_ACTIONS, N_FEATURES) or not np.all(np.isfinite(W)):
            raise ValueError(f"PolicyController: params.weights: expected {N_ACTIONS} rows of "
                             f"{N_FEATURES} finite numbers, got shape {W.shape}")
        self.W = W
        self.scale = np.concatenate([ctx.force_limit_N, ctx.moment_limit_Nm])
        self._held = np.zeros(N_ACTIONS)

    def reset(self, measurement: Measurement) -> None:
        self._held = np.zeros(N_ACTIONS)

    def update(self, t: float, measurement: Measurement, reference: Reference) -> Command:
        x = features(measurement, reference)
        if np.all(np.isfinite(x)):  # a missing reading: hold the last action
            self._held = np.clip(self.W @ x, -1.0, 1.0)
        u = self._held * self.scale
        return Command(F_B=u[:3], M_B=u[3:])


# ------------------------------------------------------------------------- fit and validate


def demonstrations(scenario: str, episodes: int, duration_s: float) -> tuple[Array, Array]:
    """(X (n, 13), A (n, 6)): the PID flown through the environment, one seed per episode;
    only the periods where no axis of its command is at a limit (a clipped action is not
    linear in anything)."""
    import gymnasium as gym

    import fwa_mj.envs  # noqa: F401  (registers the ids)
    from fwa_mj.sim import make_controller

    overrides = {"controller.kind": "pid", "duration_s": duration_s,
                 "evaluation_start_s": duration_s / 2,
                 "controller.attitude_reference.mode": "constant",
                 "noise.position_sigma_m": DEMO_NOISE["position_m"],
                 "noise.attitude_sigma_rad": DEMO_NOISE["attitude_rad"],
                 "noise.body_rate_sigma_radps": DEMO_NOISE["body_rate_radps"]}
    env = gym.make("fwa_mj/Scenario-v1", scenario=scenario, plant="reduced",
                   overrides=overrides)
    X, A = [], []
    for seed in range(episodes):
        _, info = env.reset(seed=seed)
        pid = make_controller(env.unwrapped.scenario)
        pid.reset(Measurement(**info["measurement"]))
        done = False
        while not done:
            meas, ref = Measurement(**info["measurement"]), Reference(**info["reference"])
            cmd = pid.update(info["t"], meas, ref)
            a = np.clip(env.unwrapped.action_of(cmd.F_B, cmd.M_B), -1.0, 1.0)
            if np.all(np.abs(a) < 1.0 - SATURATION_TOL):
                X.append(features(meas, ref))
                A.append(a)
            _, _, term, trunc, info = env.step(a)
            done = term or trunc
    return np.array(X), np.array(A)


def fit(X: Array, A: Array) -> tuple[Array, float]:
    """Least-squares W (6, 13) with A ~ X W^T, and the RMS residual of the normalised action."""
    Wt, *_ = np.linalg.lstsq(X, A, rcond=None)
    return Wt.T, float(np.sqrt(np.mean((X @ Wt - A) ** 2)))


def scenario_text(weights: Array, scenario_file: Path, duration_s: float) -> str:
    entry = os.path.relpath(Path(__file__).resolve(), scenario_file.resolve().parent)
    rows = "\n".join(f"      - [{', '.join(f'{w:.9g}' for w in row)}]" for row in weights)
    return f"""\
# A linear policy fitted by examples/gym_policy.py (behaviour cloning of the PID through
# the Gymnasium environment), flown as a custom controller on the article's helix.
# Regenerate: python examples/gym_policy.py --scenario {scenario_file.as_posix()}
name: gym_policy
description: "A linear policy cloned from the PID in fwa_mj.envs, on the article's helix"
duration_s: {duration_s:g}
evaluation_start_s: 2.0
initial:
  position_m: [0.0, 1.0, 0.0]
reference:
  kind: helix
  radius_m: 1.0
  omega_radps: 0.5
  climb_mps: 0.25
controller:
  kind: custom
  entry: "{Path(entry).as_posix()}:PolicyController"
  params:
    weights:
{rows}
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/gym_policy",
                    help="folder for the validation runs (created; default runs/gym_policy)")
    ap.add_argument("--scenario", help="where to write the fitted scenario "
                    "(default: OUT/gym_policy.yaml)")
    ap.add_argument("--episodes", type=int, default=3, help="PID episodes to clone (3)")
    ap.add_argument("--duration", type=float, default=6.0,
                    help="seconds per demonstration episode (6)")
    ap.add_argument("--validate-duration", type=float, default=10.0,
                    help="seconds of each validation run (10)")
    ap.add_argument("--plants", default="reduced,mujoco",
                    help="plants to validate on (reduced,mujoco)")
    args = ap.parse_args(argv)
    from fwa_mj import cli

    X, A = demonstrations("paper_spiral", args.episodes, args.duration)
    W, resid = fit(X, A)
    print(f"fitted W (6 x 13) on {len(X)} unsaturated PID periods; RMS residual "
          f"{resid:.4f} (normalised action)")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scenario_file = Path(args.scenario) if args.scenario else out / "gym_policy.yaml"
    scenario_file.write_text(scenario_text(W, scenario_file, args.validate_duration))
    print(f"wrote {scenario_file}")
    worst = 0
    for plant in args.plants.split(","):
        print(f"\n$ fwa-mj run {scenario_file} --plant {plant} --out {out} --force "
              f"--allow-code")
        code = cli.main(["run", str(scenario_file), "--plant", plant, "--out", str(out),
                         "--force", "--allow-code"])  # the scenario names this very file
        worst = max(worst, code)
    return worst


if __name__ == "__main__":
    sys.exit(main())
