"""Evaluate the paper's H-infinity policy and a random policy side by side in Gymnasium.

    python examples/gym_policies.py                 # path1..6, full paths
    python examples/gym_policies.py --duration 5 --estimator hinf --randomize 0.2

Needs the ``gym`` extra (``pip install 'omnihinf[gym]'``).
"""

from __future__ import annotations

import argparse

import gymnasium
import numpy as np

import omnihinf.gym as og


def evaluate(env, policy, seed: int) -> dict:
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    ret, errs, steps = 0.0, [info["error"]], 0
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        ret += r
        steps += 1
        if term or trunc:
            break
        errs.append(info["error"])
    e = np.array(errs)
    return {
        "return": ret,
        "steps": steps,
        "terminated": term,
        "rmse_pos": float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 2] ** 2))),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", default=",".join(f"path{i}" for i in range(1, 7)))
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--estimator", default="none", choices=["none", "hinf", "ekf"])
    ap.add_argument("--randomize", type=float, default=0.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(
        f"{'path':8s} {'policy':7s} {'return':>12s} {'steps':>6s} {'ended':>10s} "
        f"{'pos RMSE (m)':>13s}"
    )
    for path in args.paths.split(","):
        env = gymnasium.make(
            og.ENV_ID,
            path=path,
            duration=args.duration,
            estimator=args.estimator,
            randomize=args.randomize,
        )
        env.action_space.seed(args.seed)
        space = env.action_space
        policies = {"hinf": og.HInfPolicy(env), "random": lambda _obs, s=space: s.sample()}
        for name, pol in policies.items():
            m = evaluate(env, pol, args.seed)
            ended = "terminated" if m["terminated"] else "truncated"
            print(
                f"{path:8s} {name:7s} {m['return']:12.4e} {m['steps']:6d} {ended:>10s} "
                f"{m['rmse_pos']:13.3e}"
            )
        env.close()


if __name__ == "__main__":
    main()
