r"""``omnihinf certify``: check the paper's H-infinity claim along a run, step by step.

At each sampled control step ``k`` of a closed-loop run (:func:`omnihinf.sim.experiment.run`)
the controller's own step is rebuilt: the model linearised at ``(x_hat_k, u_{k-1})``
(eqs. (32)-(33)), ``P_k`` of eq. (52) (Schur solve) and ``K_k = (1/r) B' P_k``. Frozen
at that step, the error dynamics (46) under the law (53) are

.. math::
    \dot e = A_{cl} e + L \tilde d, \quad A_{cl} = A - B K_k, \quad z = Q^{1/2} e ,

and the paper's claim (61)-(62) is that the L2 gain from ``d~`` to ``z`` is at most
``rho``. For every sample the module computes with python-control

* ``gamma = ||Q^{1/2} (sI - A_cl)^{-1} L||_inf`` (:func:`control.linfnorm`, SLICOT
  ``AB13DD`` through slycot) and ``gamma / rho``;
* the eigenvalues of ``A_cl`` and the stability margin ``-max Re(lambda)`` (1/s);
* the sampled-data check: ``(A, B)`` discretised with a zero-order hold at ``dt``
  (:func:`control.c2d`), ``max |eig(A_d - B_d K_k)|`` which must be below 1;
* the same three numbers for the *plant's* linearisation at the true state (its own
  form and parameters, Coulomb slope through ``tanh``), the loop that is really closed.

The claim holds at a sample when ``gamma <= rho (1 + tol)``, the margin is positive and
the spectral radius is below 1; ``certificate.csv`` has one row per sample,
``certificate.json`` the worst sample and the intervals where the claim fails, and
``certificate.png`` ``gamma / rho`` and the margins against time.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from omnihinf.control.tuning import tune
from omnihinf.errors import ConfigError
from omnihinf.io import atomic_write_json, atomic_write_text
from omnihinf.model.equations import Form, OmniModel
from omnihinf.model.linearisation import linearise
from omnihinf.riccati import solve_hinf_care
from omnihinf.sim.experiment import RunConfig, run

#: Relative tolerance of ``gamma <= rho`` (the norm is computed to 1e-10 relative).
GAMMA_TOL = 1e-6

COLUMNS = [
    "step",
    "t",
    "gamma",
    "rho",
    "gamma_over_rho",
    "margin",
    "max_abs_eig",
    "spectral_radius",
    "gamma_plant",
    "gamma_plant_over_rho",
    "margin_plant",
    "spectral_radius_plant",
    "holds",
    "holds_plant",
]


@dataclass
class Certificate:
    """Result of :func:`certify`: ``rows`` (dicts with :data:`COLUMNS`) and ``summary``."""

    rows: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)


def _loop_numbers(ct, A, B, K, Qh, dt: float) -> tuple[float, float, float, float]:
    """``(gamma, margin, max |eig|, spectral radius of the ZOH loop)`` of one loop."""
    Acl = A - B @ K
    lam = np.linalg.eigvals(Acl)
    margin = float(-lam.real.max())
    if margin > 0:
        g = ct.ss(Acl, np.eye(6), Qh, np.zeros((6, 6)))
        gamma = float(ct.linfnorm(g, tol=1e-10)[0])
    else:
        gamma = float("inf")  # unstable frozen loop: no finite H-infinity norm
    sysd = ct.c2d(ct.ss(A, B, np.eye(6), np.zeros((6, 4))), dt, method="zoh")
    specrad = float(np.abs(np.linalg.eigvals(sysd.A - sysd.B @ K)).max())
    return gamma, margin, float(np.abs(lam).max()), specrad


def _intervals(t: np.ndarray, bad: np.ndarray) -> list[list[float]]:
    """``[[t_start, t_end], ...]`` of the runs of consecutive failing samples."""
    out, start = [], None
    for j, b in enumerate(bad):
        if b and start is None:
            start = j
        if not b and start is not None:
            out.append([float(t[start]), float(t[j - 1])])
            start = None
    if start is not None:
        out.append([float(t[start]), float(t[-1])])
    return out


def certify(cfg: RunConfig, every: int = 100, progress=None) -> Certificate:
    """Run ``cfg`` and check the claim at every ``every``-th step (module docstring).

    Parameters
    ----------
    cfg : RunConfig
        The run (path, robot, controller model, plant, estimator, ...).
    every : int
        Sample every this many control steps (>= 1); the last step is always sampled.
    progress : callable, optional
        ``progress(done, total)`` over the samples.
    """
    from omnihinf.errors import require

    ct = require("control", "control", "certify")
    if not (isinstance(every, (int, np.integer)) and every >= 1):
        raise ConfigError(f"every: need a whole number of steps >= 1, got {every!r}")
    if cfg.faults is not None:
        raise ConfigError(
            "faults: the certificate rebuilds the nominal controller step; run it without faults"
        )
    res = run(cfg)
    model = OmniModel(cfg.params, cast("Form", cfg.model))
    w = cfg.weights if cfg.weights is not None else tune(cfg.params, cfg.dt, cfg.model)
    Qh = np.real(_sqrtm_psd(w.Q))
    pp = cfg.plant_params if cfg.plant_params is not None else cfg.params
    # RunConfig checks the plant's name
    plant_form = cast("Form", cfg.plant if cfg.plant != "mujoco" else "rigid")
    plant_lin = OmniModel(pp, plant_form).smooth()
    K_steps = len(res.t)
    steps = list(range(0, K_steps, every))
    if steps[-1] != K_steps - 1:
        steps.append(K_steps - 1)
    rows = []
    for j, k in enumerate(steps):
        u_last = res.u[k - 1] if k > 0 else np.zeros(4)
        A, B = linearise(model, res.x_hat[k], u_last)
        P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method="schur")
        K = (B.T @ P) / w.r
        g, m, mx, sr = _loop_numbers(ct, A, B, K, Qh, cfg.dt)
        Ap, Bp = linearise(plant_lin, res.x[k], u_last)
        gp, mp, _, srp = _loop_numbers(ct, Ap, Bp, K, Qh, cfg.dt)
        rows.append(
            {
                "step": k,
                "t": float(res.t[k]),
                "gamma": g,
                "rho": w.rho,
                "gamma_over_rho": g / w.rho,
                "margin": m,
                "max_abs_eig": mx,
                "spectral_radius": sr,
                "gamma_plant": gp,
                "gamma_plant_over_rho": gp / w.rho,
                "margin_plant": mp,
                "spectral_radius_plant": srp,
                "holds": bool(g <= w.rho * (1 + GAMMA_TOL) and m > 0 and sr < 1),
                "holds_plant": bool(gp <= w.rho * (1 + GAMMA_TOL) and mp > 0 and srp < 1),
            }
        )
        if progress is not None:
            progress(j + 1, len(steps))
    return Certificate(rows, summarise(rows, cfg, res))


def _sqrtm_psd(Q: np.ndarray) -> np.ndarray:
    lam, V = np.linalg.eigh(Q)
    return (V * np.sqrt(np.clip(lam, 0.0, None))) @ V.T


def summarise(rows: list[dict], cfg: RunConfig, res=None) -> dict:
    """Worst samples and failing intervals of the certificate rows."""
    t = np.array([r["t"] for r in rows])
    ratio = np.array([r["gamma_over_rho"] for r in rows])
    ratio_p = np.array([r["gamma_plant_over_rho"] for r in rows])
    worst = int(np.argmax(ratio))
    worst_p = int(np.argmax(ratio_p))
    out = {
        "path": cfg.path,
        "model": cfg.model,
        "plant": cfg.plant,
        "dt": cfg.dt,
        "estimator": cfg.estimator,
        "samples": len(rows),
        "rho": rows[0]["rho"],
        "worst": rows[worst],
        "worst_plant": rows[worst_p],
        "min_margin": float(min(r["margin"] for r in rows)),
        "max_spectral_radius": float(max(r["spectral_radius"] for r in rows)),
        "min_margin_plant": float(min(r["margin_plant"] for r in rows)),
        "max_spectral_radius_plant": float(max(r["spectral_radius_plant"] for r in rows)),
        "holds": bool(all(r["holds"] for r in rows)),
        "holds_plant": bool(all(r["holds_plant"] for r in rows)),
        "fails_at": _intervals(t, np.array([not r["holds"] for r in rows])),
        "fails_plant_at": _intervals(t, np.array([not r["holds_plant"] for r in rows])),
    }
    if res is not None:
        from omnihinf.sim.metrics import rmse

        out["rmse_position_m"] = float(np.hypot(*rmse(res.x, res.x_ref)[[0, 2]]))
    return out


def write(cert: Certificate, out: str | Path, plot: bool = True) -> Path:
    """Write ``certificate.csv``, ``certificate.json`` (and ``certificate.png``) in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    wr.writeheader()
    for r in cert.rows:
        wr.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write_text(out / "certificate.csv", buf.getvalue())
    atomic_write_json(out / "certificate.json", cert.summary)
    if plot:
        plot_certificate(cert.rows, out / "certificate.png", title=cert.summary.get("path", ""))
    return out


def read_rows(path: str | Path) -> list[dict]:
    """Rows of a ``certificate.csv`` (numbers as floats, ``holds*`` as bools)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    conv = []
    for r in rows:
        conv.append(
            {
                k: (v == "True" if k.startswith("holds") else int(v) if k == "step" else float(v))
                for k, v in r.items()
            }
        )
    return conv


def plot_certificate(rows: list[dict], path: str | Path, title: str = "") -> None:
    """``gamma / rho`` (controller model and plant) and the stability margins against t."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = np.array([r["t"] for r in rows])
    fig = Figure(figsize=(7, 5.5))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(t, [r["gamma_over_rho"] for r in rows], label="controller model")
    ax1.plot(t, [r["gamma_plant_over_rho"] for r in rows], "--", label="plant")
    ax1.axhline(1.0, color="C3", lw=1, label="claim: gamma = rho")
    ax1.set_ylabel("gamma / rho")
    ax1.legend(fontsize=8)
    ax1.set_title(f"H-infinity certificate {title}")
    ax2.semilogy(t, [max(r["margin"], 1e-12) for r in rows], label="margin (1/s)")
    ax2.semilogy(
        t, [max(r["margin_plant"], 1e-12) for r in rows], "--", label="margin, plant (1/s)"
    )
    ax2.semilogy(
        t,
        [max(1 - r["spectral_radius"], 1e-12) for r in rows],
        ":",
        label="1 - spectral radius (ZOH)",
    )
    ax2.set_xlabel("t (s)")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def report_lines(summary: dict) -> list[str]:
    """Human-readable lines: the worst step and where the claim fails."""
    w, wp = summary["worst"], summary["worst_plant"]
    lines = [
        f"{summary['path']}: {summary['samples']} samples, rho = {summary['rho']:.6g}",
        f"worst step {w['step']} (t = {w['t']:.3f} s): gamma/rho = {w['gamma_over_rho']:.6f}, "
        f"margin {w['margin']:.4g} 1/s, spectral radius {w['spectral_radius']:.6f}",
        f"plant loop worst step {wp['step']} (t = {wp['t']:.3f} s): gamma/rho = "
        f"{wp['gamma_plant_over_rho']:.6f}, margin {wp['margin_plant']:.4g} 1/s",
    ]
    for key, label in (("fails_at", "controller-model loop"), ("fails_plant_at", "plant loop")):
        if summary[key]:
            spans = ", ".join(f"{a:.3f}-{b:.3f} s" for a, b in summary[key])
            lines.append(f"CLAIM FAILS ({label}) at t = {spans}")
        else:
            lines.append(f"claim holds ({label}) at every sample")
    return lines
