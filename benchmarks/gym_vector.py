"""Env-steps per second: the native vector env against SyncVectorEnv of the same env.

Both step ``N`` copies of ``omnihinf/OmniRobot-v0`` (default settings, path1) with the
same random actions for a fixed wall-clock budget, alternating in rounds so a busy machine
slows both alike. Writes JSON (``--json``) with the rates and their ratio per ``N``.

    python benchmarks/gym_vector.py --copies 16,64,256 --seconds 3 --json out.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import gymnasium
import numpy as np

import omnihinf.gym as og


def rate(env, n: int, seconds: float, rng) -> float:
    env.reset(seed=0)
    actions = rng.uniform(-0.3, 0.3, (64, n, 4)).astype(np.float32)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        env.step(actions[steps % 64])
        steps += 1
    return steps * n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", default="16,64,256")
    ap.add_argument("--seconds", type=float, default=3.0, help="per env and round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    out = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "seconds_per_round": args.seconds,
        "rounds": args.rounds,
        "rows": [],
    }
    for n in (int(c) for c in args.copies.split(",")):
        vec = gymnasium.make_vec(og.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
        sync = gymnasium.make_vec(og.ENV_ID, num_envs=n, vectorization_mode="sync")
        rv, rs = [], []
        for _ in range(args.rounds):
            rv.append(rate(vec, n, args.seconds, rng))
            rs.append(rate(sync, n, args.seconds, rng))
        row = {
            "copies": n,
            "vector_steps_per_s": float(np.median(rv)),
            "sync_steps_per_s": float(np.median(rs)),
        }
        row["ratio"] = row["vector_steps_per_s"] / row["sync_steps_per_s"]
        out["rows"].append(row)
        print(
            f"N={n:5d}  vector {row['vector_steps_per_s']:10.0f}/s  sync "
            f"{row['sync_steps_per_s']:10.0f}/s  ratio {row['ratio']:.2f}"
        )
        vec.close()
        sync.close()
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
