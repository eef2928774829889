#!/usr/bin/env python3
"""Train a hover policy with PPO (stable-baselines3) on the batched reduced plant, then judge
it on the task's held-out episodes against the constant hover action and the rig's PID.

    pip install -e ".[rl]"                      # stable-baselines3 and a CPU build of torch
    python tools/train_ppo.py                   # about 6 CPU minutes (docs/rl.md)
    python tools/train_ppo.py --write-docs      # ... and regenerate docs/rl.md's results
    python tools/train_ppo.py --smoke           # a few hundred steps, no evaluation table

Training: PPO with an MLP policy on ``FlightVectorEnv`` (fwa_mj.envs; SAME_STEP auto-reset,
through fwa_mj.envs.sb3.SB3VecEnv), --envs sub-environments flying the training episodes of
scenarios/sweeps/hover_randomised.yaml (random start, mass, inertia, steady wind, sensor noise;
training draws the sweep indices after the held-out ones) on the reduced plant, observations
and rewards normalised by SB3's VecNormalize. The episodes are --train-duration s long; the
evaluation flies the task's own 10 s.

Evaluation: the sweep's held-out samples 0..N-1 (N = --episodes, 20 by default), each flown
through ``FlightEnv`` (the rig's own closed loop, fwa_mj.sim.ClosedLoop) on the reduced plant
it trained on and on the scenario's own flapping MuJoCo plant (--plants) by three
policies: the trained one (deterministic), the constant hover action of the nominal aircraft
(a[2] = m g / F_z limit, the rest 0) and the rig's cascaded PID (controller.kind: pid, flown
on the environment's readings as any controller is). Per policy: mean return, mean position
RMSE (|p - p_ref| over every period the episode flew) and how many episodes reached the end.
The same episodes are sweep samples, so ``fwa-mj sweep scenarios/sweeps/hover_randomised.yaml
--set plant.kind=reduced --set controller.kind=pid`` reflies the PID row's flights.

--write-docs replaces the table between the markers in docs/rl.md and writes
docs/rl_results.json, with the training's wall time, its CPU time, the CPU it ran on and the
load averages seen (the machine may be shared), the library versions and the settings.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "rl.md"
RESULTS_JSON = ROOT / "docs" / "rl_results.json"
BEGIN, END = "<!-- BEGIN train_ppo results -->", "<!-- END train_ppo results -->"
TASK = "hover_randomised"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


@dataclass
class EpisodeResult:
    sample: int
    ret: float
    rmse_m: float
    periods: int
    completed: bool
    reason: str


# ---------------------------------------------------------------------------- training


def make_training_env(n_envs: int, duration_s: float, seed: int) -> Any:
    from gymnasium.vector import AutoresetMode
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from fwa_mj.envs import FlightVectorEnv
    from fwa_mj.envs.sb3 import SB3VecEnv

    env = FlightVectorEnv(n_envs, randomisation=TASK, plant="reduced",
                          overrides={"duration_s": duration_s,
                                     "evaluation_start_s": min(2.0, duration_s / 2)},
                          autoreset_mode=AutoresetMode.SAME_STEP)
    venv = SB3VecEnv(env)
    venv.seed(seed)
    return VecNormalize(VecMonitor(venv), norm_obs=True, norm_reward=True, gamma=0.99)


def _Progress(every: int, w0: float) -> Any:
    """An SB3 callback printing the recent episodes' mean return and length every `every`
    steps (what a person watching a training wants to see)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Progress(BaseCallback):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__()
            self.next = every

        def _on_step(self) -> bool:
            if every and self.num_timesteps >= self.next:
                self.next += every
                eps = list(self.model.ep_info_buffer)
                if eps:
                    print(f"  {self.num_timesteps:>9,} steps  {time.perf_counter() - w0:6.0f} s"
                          f"  last {len(eps)} episodes: return "
                          f"{np.mean([e['r'] for e in eps]):8.1f}, length "
                          f"{np.mean([e['l'] for e in eps]):5.0f}", flush=True)
            return True

    return Progress()


def train(args: argparse.Namespace) -> tuple[Any, Any, dict[str, Any]]:
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(args.threads)
    venv = make_training_env(args.envs, args.train_duration, args.seed)
    model = PPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=args.batch_size,
                n_epochs=args.epochs, learning_rate=args.learning_rate, gamma=0.99,
                gae_lambda=0.95, clip_range=0.2, ent_coef=0.0,
                policy_kwargs={"net_arch": [64, 64], "log_std_init": -1.0},
                seed=args.seed, device="cpu", verbose=0)
    load0 = os.getloadavg()
    w0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=args.steps, progress_bar=False,
                callback=_Progress(args.report_every, w0))
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    venv.training = False
    info = {"wall_s": wall, "cpu_s": cpu, "timesteps": int(model.num_timesteps),
            "load_before": load0, "load_after": os.getloadavg()}
    return model, venv, info


# ---------------------------------------------------------------------------- evaluation


def _fly(env: Any, sample: int, act: Any) -> EpisodeResult:
    """One held-out episode through `env` (a FlightEnv); act(obs, info) -> action."""
    obs, info = env.reset(options={"sample": sample})
    ret, sq, n = 0.0, 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(act(obs, info))
        ret += r
        st, ref = info["state"], info["reference"]
        e = np.asarray(st["p_W"]) - np.asarray(ref["p_W"])
        if np.all(np.isfinite(e)):
            sq += float(e @ e)
            n += 1
        if term or trunc:
            return EpisodeResult(sample, ret, float(np.sqrt(sq / max(n, 1))), n,
                                 bool(trunc and not term), str(info.get("reason", "")))


def evaluate(model: Any, venv: Any, plant: str, episodes: int,
             duration_s: float | None = None) -> dict[str, list[EpisodeResult]]:
    from fwa_mj.control.base import Measurement, Reference
    from fwa_mj.envs import FlightEnv
    from fwa_mj.sim import make_controller

    ov: dict[str, Any] = {"controller.kind": "pid"}
    if duration_s is not None:
        ov.update({"duration_s": duration_s, "evaluation_start_s": min(2.0, duration_s / 2)})
    env = FlightEnv(randomisation=TASK, plant=plant, overrides=ov)
    sc = env.scenario
    hover = np.zeros(6, dtype=np.float32)
    hover[2] = sc.aircraft.mass_kg * sc.aircraft.gravity_mps2 / sc.plant.limits.force_N[2]

    def trained(obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        a, _ = model.predict(venv.normalize_obs(obs[None]), deterministic=True)
        return np.asarray(a[0], dtype=np.float32)

    def constant(obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return hover

    pid_state: dict[str, Any] = {}

    def pid(obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        if info["t"] == 0.0 or "ctrl" not in pid_state:
            pid_state["ctrl"] = make_controller(env.episode_scenario)
            pid_state["ctrl"].reset(Measurement(**info["measurement"]))
        cmd = pid_state["ctrl"].update(info["t"], Measurement(**info["measurement"]),
                                       Reference(**info["reference"]))
        return np.asarray(env.action_of(cmd.F_B, cmd.M_B), dtype=np.float32)

    out: dict[str, list[EpisodeResult]] = {}
    for name, act in (("PPO (trained)", trained), ("constant hover action", constant),
                      ("PID (the rig's)", pid)):
        results = []
        for i in range(episodes):
            pid_state.clear()
            results.append(_fly(env, i, act))
        out[name] = results
    return out


# ---------------------------------------------------------------------------- reporting


def summary(results: dict[str, list[EpisodeResult]]) -> dict[str, dict[str, float]]:
    return {name: {"mean_return": float(np.mean([r.ret for r in rs])),
                   "mean_rmse_m": float(np.mean([r.rmse_m for r in rs])),
                   "completed": sum(r.completed for r in rs), "episodes": len(rs),
                   "mean_periods": float(np.mean([r.periods for r in rs]))}
            for name, rs in results.items()}


def table(per_plant: dict[str, dict[str, dict[str, float]]]) -> str:
    lines = ["| plant | policy | mean return | mean position RMSE | episodes completed |",
             "|---|---|---:|---:|---:|"]
    for plant, rows in per_plant.items():
        for name, s in rows.items():
            lines.append(f"| {plant} | {name} | {s['mean_return']:.1f} | "
                         f"{s['mean_rmse_m'] * 1000:.1f} mm | "
                         f"{s['completed']} / {s['episodes']} |")
    return "\n".join(lines)


def write_docs(text: str, payload: dict[str, Any]) -> None:
    doc = DOC.read_text()
    if BEGIN not in doc or END not in doc:
        raise SystemExit(f"{DOC}: the markers {BEGIN} ... {END} are missing")
    head, rest = doc.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    DOC.write_text(f"{head}{BEGIN}\n{text}\n{END}{tail}")
    RESULTS_JSON.write_text(json.dumps(payload, indent=2) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=2_000_000, help="PPO timesteps (2M)")
    ap.add_argument("--envs", type=int, default=32, help="sub-environments (32)")
    ap.add_argument("--n-steps", type=int, default=128, help="rollout length per env (128)")
    ap.add_argument("--batch-size", type=int, default=1024, help="minibatch size (1024)")
    ap.add_argument("--epochs", type=int, default=5, help="PPO epochs per rollout (5)")
    ap.add_argument("--learning-rate", type=float, default=3e-4)
    ap.add_argument("--train-duration", type=float, default=5.0,
                    help="seconds per training episode (5)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--report-every", type=int, default=50_000,
                    help="print the training's progress every this many steps (0: never)")
    ap.add_argument("--eval-duration", type=float, default=None,
                    help="seconds per evaluation episode (default: the task's 10)")
    ap.add_argument("--episodes", type=int, default=20, help="held-out episodes (20)")
    ap.add_argument("--plants", default="reduced,mujoco",
                    help="evaluation plants (reduced,mujoco: the training plant and the "
                    "scenario's own flapping one)")
    ap.add_argument("--out", default="runs/ppo_hover", help="where the model is saved")
    ap.add_argument("--write-docs", action="store_true",
                    help="regenerate docs/rl.md's results table and docs/rl_results.json")
    ap.add_argument("--json", help="also write the summary and every episode to this file")
    ap.add_argument("--smoke", action="store_true",
                    help="a few hundred steps and one short evaluation episode (CI)")
    args = ap.parse_args(argv)
    if args.smoke:
        args.steps, args.envs, args.n_steps, args.batch_size = 256, 4, 32, 64
        args.epochs, args.episodes, args.train_duration = 1, 1, 0.5
        args.eval_duration, args.report_every = 0.5, 0
    import stable_baselines3
    import torch

    print(f"training PPO on {TASK} (reduced plant): {args.steps:,} steps, {args.envs} envs, "
          f"{os.cpu_count()} cores ({cpu_model()}), load {os.getloadavg()[0]:.2f}")
    model, venv, info = train(args)
    print(f"trained {info['timesteps']:,} steps in {info['wall_s']:.1f} s wall, "
          f"{info['cpu_s']:.1f} s CPU")
    out = Path(args.out)
    if not args.smoke:
        out.mkdir(parents=True, exist_ok=True)
        model.save(out / "ppo_hover.zip")
        venv.save(str(out / "vecnormalize.pkl"))
    per_plant: dict[str, dict[str, dict[str, float]]] = {}
    episodes: dict[str, Any] = {}
    for plant in args.plants.split(","):
        res = evaluate(model, venv, plant, args.episodes, args.eval_duration)
        per_plant[plant] = summary(res)
        episodes[plant] = {k: [vars(r) for r in v] for k, v in res.items()}
    text = table(per_plant)
    print(text)
    trained = per_plant["reduced"]["PPO (trained)"] if "reduced" in per_plant else None
    const = per_plant["reduced"]["constant hover action"] if "reduced" in per_plant else None
    if trained and const:
        ahead = (trained["mean_return"] > const["mean_return"]
                 and trained["mean_rmse_m"] < const["mean_rmse_m"])
        print(f"trained policy ahead of the constant action on return and RMSE: {ahead}")
    payload = {"training": info, "settings": vars(args), "cpu": cpu_model(),
               "cores": os.cpu_count(), "torch": torch.__version__,
               "stable_baselines3": stable_baselines3.__version__, "summary": per_plant,
               "episodes": episodes}
    if args.json:
        Path(args.json).write_text(json.dumps(payload, indent=2) + "\n")
    if args.write_docs:
        load = info["load_before"], info["load_after"]
        note = (f"\nTrained {info['timesteps']:,} steps in {info['wall_s'] / 60:.1f} min wall "
                f"({info['cpu_s'] / 60:.1f} min CPU) on {os.cpu_count()} cores of an "
                f"{cpu_model()}, torch {torch.__version__} on {args.threads} thread(s), "
                f"stable-baselines3 {stable_baselines3.__version__}; load average "
                f"{load[0][0]:.1f} before and {load[1][0]:.1f} after (the machine was "
                f"shared: the wall time is an upper bound). {args.envs} envs, rollouts of "
                f"{args.n_steps}, minibatch {args.batch_size}, {args.epochs} epochs, "
                f"{args.train_duration:g} s training episodes, seed {args.seed}; "
                f"{args.episodes} held-out episodes (sweep samples 0-{args.episodes - 1}). "
                f"Regenerate: `python tools/train_ppo.py --write-docs`.")
        write_docs(text + "\n" + note, payload)
        print(f"wrote {DOC} and {RESULTS_JSON}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
