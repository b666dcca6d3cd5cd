r"""Export the C core for a robot: ``omnihinf codegen``.

:func:`generate` writes a self-contained C99 folder: the core's sources (the same files
the Python binding compiles, ``csrc/``), ``omnihinf_config.h`` with the robot's
parameters, the period, the controller's weights and the filter's matrices baked in as
constants, the public header ``omnihinf.h``, its implementation ``omnihinf.c``, an
``example_main.c`` that closes a loop on the built-in RK4 plant and prints the tracking
RMSE and the step time, a ``Makefile``, a ``CMakeLists.txt``, a README and
``targets/``: bare-metal mains for the QEMU MPS2 boards (what ``omnihinf pil`` runs,
:mod:`omnihinf.core.pil`) and skeletons for an STM32F4 and a Teensy 4.x.

With ``float32=True`` the Riccati solve runs on the state scaled by
:func:`solve_scaling` (baked in as ``OMNIHINF_SCALE``), so that single precision holds
across robots; a robot whose scaled problem is still ill-conditioned is refused
(:func:`check_float32`).

The API (``omnihinf_real`` is ``double``, or ``float`` with ``float32=True``)::

    size_t omnihinf_ctrl_size(void);
    int  omnihinf_ctrl_init(omnihinf_ctrl *c);
    int  omnihinf_ctrl_step(omnihinf_ctrl *c, const omnihinf_real x_hat[6],
                            const omnihinf_real x_ref[6], omnihinf_real u[4]);
    void omnihinf_ctrl_applied(omnihinf_ctrl *c, const omnihinf_real u[4]);
    size_t omnihinf_filter_size(void);
    int  omnihinf_filter_init(omnihinf_filter *f, const omnihinf_real x0[6]);
    int  omnihinf_filter_update(omnihinf_filter *f, const omnihinf_real y[3]);
    int  omnihinf_filter_predict(omnihinf_filter *f, const omnihinf_real u[4]);
    void omnihinf_filter_state(const omnihinf_filter *f, omnihinf_real x[6]);

The controller baked in is :class:`~omnihinf.control.HInfController` with
``saturate=True`` (torques clipped at ``u_max``) on the given form, weights and design
(``OMNIHINF_DESIGN``: the sampled game designed for ``OMNIHINF_DT``, or the paper's
continuous-time law); the
filter is :func:`~omnihinf.estimation.filters.make_estimator` ``("hinf", ...)`` for the given
sensor noise, starting from its default ``P0``.
"""

from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

import numpy as np

from omnihinf.control.sampled import DEFAULT_DESIGN, check_design
from omnihinf.control.tuning import HInfWeights, tune, user_weights
from omnihinf.core import sources
from omnihinf.errors import ConfigError
from omnihinf.estimation.filters import DEFAULT_NOISE, DEFAULT_THETA, make_estimator
from omnihinf.model.equations import OmniModel, check_form
from omnihinf.model.params import RobotParams

#: Core sources copied into the folder (the binding's loop and module stay behind;
#: ``oh_config.h`` is generated, not copied).
CORE_FILES = tuple(h for h in sources.HEADERS if h != "oh_config.h") + sources.LIBRARY
#: The C files of the library in the generated folder (the core's and the API's).
LIBRARY_SOURCES = sources.LIBRARY + sources.EXPORT
#: Files written by :func:`generate` besides :data:`CORE_FILES` and ``oh_config.h``.
GENERATED = (
    "omnihinf_config.h",
    "omnihinf.h",
    "omnihinf.c",
    "example_main.c",
    "Makefile",
    "CMakeLists.txt",
    "README.md",
)
#: Files of ``targets/`` (bare-metal mains, startup, linker script, Makefile).
TARGET_FILES = (
    "Makefile",
    "mps2.ld",
    "startup_cortex_m.c",
    "startup_cortex_m.h",
    "semihost.h",
    "pil_main.c",
    "stm32f4_main.c",
    "teensy4_main.c",
)


def _num(v: float, float32: bool) -> str:
    v = float(v)
    if not np.isfinite(v):
        raise ConfigError(f"codegen: a baked-in value is not finite ({v!r})")
    text = f"{v:.17g}"
    if "e" not in text and "." not in text and "n" not in text:
        text += ".0"
    return f"OH_R({text})" if float32 else text


def _array(name: str, a, float32: bool) -> str:
    vals = ", ".join(_num(v, float32) for v in np.asarray(a, dtype=float).ravel())
    return f"#define {name} {{{vals}}}\n"


def solve_scaling(model: OmniModel, w: HInfWeights) -> np.ndarray:
    r"""State scaling ``D`` of the float32 Riccati solve, from the double solution at rest.

    ``D_i = 2^round(-log2(P_ii) / 2)`` with ``P`` the solution of the controller's
    equation at ``x = 0, u = 0`` in double precision, so that ``P_s = D P D`` has a
    diagonal within a factor ``sqrt(2)`` of one and the scaled equation
    ``A_s = D^-1 A D``, ``S_s = D^-1 S D^-1``, ``Q_s = D Q D`` is balanced (the
    solve's pivots, residual and stopping tests are then relative to every entry, not
    to the largest). Powers of two make the scaling exact in binary floating point.

    Returns
    -------
    ndarray, shape (6,)
        The scaling (dimensionless factors on the state's units).
    """
    from omnihinf.model.linearisation import linearise
    from omnihinf.riccati import solve_hinf_care

    A, B = linearise(model, np.zeros(6), np.zeros(4))
    P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method="schur")
    return np.exp2(np.round(-0.5 * np.log2(np.diag(P))))


#: Largest condition number of the scaled problem that ``float32=True`` accepts.
FLOAT32_COND_MAX = 1e3
#: Condition number of the unscaled problem above which the double build scales too.
DOUBLE_COND_MAX = 1e8


def _lyapunov_operator(Ac: np.ndarray) -> np.ndarray:
    """Matrix of ``X -> Ac' X + X Ac`` on the 21 symmetric unknowns (the C core's)."""
    sym = [(i, j) for i in range(6) for j in range(i, 6)]
    L = np.zeros((len(sym), len(sym)))
    for c, (k, m) in enumerate(sym):
        E = np.zeros((6, 6))
        E[k, m] = E[m, k] = 1.0
        R = Ac.T @ E + E @ Ac
        L[:, c] = [R[i, j] for i, j in sym]
    return L


def conditioning(model: OmniModel, w: HInfWeights, scale) -> dict:
    r"""Condition numbers of the (scaled) Riccati problem the solve works on.

    At rest (``x = 0, u = 0``), in the coordinates ``z = D^{-1} x`` of ``scale``: the
    Hamiltonian ``[[A_s, -S_s], [-Q_s, -A_s']]`` (the cold solve's sign iteration and
    its LU), the Lyapunov operator of ``A_s - S_s P_s`` (every Newton step) and
    ``P_s``. A relative error of about ``kappa * 1.2e-7`` enters each of them in single
    precision.

    Returns
    -------
    dict
        ``hamiltonian``, ``lyapunov``, ``P`` (2-norm condition numbers) and ``worst``.
    """
    from omnihinf.model.linearisation import linearise
    from omnihinf.riccati import solve_hinf_care

    A, B = linearise(model, np.zeros(6), np.zeros(4))
    S = (2.0 / w.r) * B @ B.T - np.eye(6) / w.rho**2
    P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method="schur")
    D, Di = np.diag(scale), np.diag(1.0 / np.asarray(scale))
    As, Ss, Qs, Ps = Di @ A @ D, Di @ S @ Di, D @ w.Q @ D, D @ P @ D
    out = {
        "hamiltonian": float(np.linalg.cond(np.block([[As, -Ss], [-Qs, -As.T]]))),
        "lyapunov": float(np.linalg.cond(_lyapunov_operator(As - Ss @ Ps))),
        "P": float(np.linalg.cond(Ps)),
    }
    out["worst"] = max(out.values())
    return out


def check_float32(model: OmniModel, w: HInfWeights, scale) -> dict:
    """Raise ``ConfigError`` when single precision cannot serve this robot; the figures.

    The refusal names the condition number and the way out (a double build).
    """
    c = conditioning(model, w, scale)
    if not (c["worst"] <= FLOAT32_COND_MAX):
        raise ConfigError(
            f"float32: the scaled Riccati problem of this robot, period and weights has "
            f"condition number {c['worst']:.3g} (> {FLOAT32_COND_MAX:g}); single precision "
            "would not find a gain reliably; generate the double build (float32=False)"
        )
    return c


def _config_header(
    model: OmniModel, w: HInfWeights, filt, dt: float, float32: bool, noise, scale
) -> str:
    p = model.params
    lines = [
        "/* Generated by omnihinf codegen: the robot, period and weights baked in.",
        " * Regenerate instead of editing. Units: SI (kg, m, s, N m, rad). */",
        "#ifndef OMNIHINF_CONFIG_H",
        "#define OMNIHINF_CONFIG_H",
        "",
    ]
    if float32:
        lines += ["#ifndef OMNIHINF_FLOAT32", "#define OMNIHINF_FLOAT32", "#endif", ""]
    lines.append('#include "oh_core.h"\n')
    lines.append(f"/* model form: {model.form}; controller friction law: {model.friction} */")
    for key in ("M", "J", "r", "d", "I", "Bv", "Bvn", "Bw", "Cv", "Cvn", "Cw", "u_max"):
        lines.append(f"#define OMNIHINF_{key.upper()} {_num(getattr(p, key), float32)}")
    lines.append(f"#define OMNIHINF_EPS {_num(model.eps, float32)}")
    lines.append(f"#define OMNIHINF_PAPER {_num(1.0 if model.form == 'paper' else 0.0, float32)}")
    lines.append(
        f"#define OMNIHINF_SMOOTH {_num(1.0 if model.friction == 'tanh' else 0.0, float32)}"
    )
    lines.append(f"#define OMNIHINF_DT {_num(dt, float32)}")
    lines.append(f"/* controller design: {w.design} (1: the sampled game for OMNIHINF_DT) */")
    lines.append(f"#define OMNIHINF_DESIGN {_num(1.0 if w.design == 'discrete' else 0.0, float32)}")
    lines.append(f"#define OMNIHINF_R_WEIGHT {_num(w.r, float32)}")
    lines.append(f"#define OMNIHINF_RHO {_num(w.rho, float32)}")
    lines.append(_array("OMNIHINF_Q", w.Q, float32))
    lines.append("/* state scaling of the Riccati solve (all ones: none) */")
    lines.append(_array("OMNIHINF_SCALE", scale, float32))
    lines.append(
        f"/* filter: sensor noise std {noise[0]:g} m, {noise[1]:g} rad; theta {filt.theta:g} */"
    )
    lines.append(f"#define OMNIHINF_THETA {_num(filt.theta, float32)}")
    lines.append(_array("OMNIHINF_FQ", filt.Q, float32))
    lines.append(_array("OMNIHINF_FW", filt.W, float32))
    lines.append(_array("OMNIHINF_FCTRIC", filt.CtRiC, float32))
    lines.append(_array("OMNIHINF_FRINV", filt.R_inv, float32))
    lines.append(_array("OMNIHINF_FP0", filt.P, float32))
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def _template(name: str) -> str:
    return (
        resources.files("omnihinf.core")
        .joinpath("csrc")
        .joinpath("export")
        .joinpath(*name.split("/"))
        .read_text()
    )


def generate(
    out,
    params: RobotParams | None = None,
    dt: float = 1e-3,
    form: str = "rigid",
    rho: float | None = None,
    r: float | None = None,
    float32: bool = False,
    noise=DEFAULT_NOISE,
    theta: float = DEFAULT_THETA,
    design: str = DEFAULT_DESIGN,
) -> list[Path]:
    """Write the C folder for ``params`` sampled at ``dt`` into ``out``.

    Parameters
    ----------
    out : str or Path
        Target folder (created; existing generated files are replaced).
    params : RobotParams, optional
        The robot (default :class:`RobotParams`).
    dt : float
        Control period, s.
    form : {"rigid", "paper"}
        Model form of the controller and filter.
    rho, r : float, optional
        Attenuation level and input weight (default: :func:`omnihinf.control.tuning.tune`);
        see :func:`omnihinf.control.tuning.user_weights`.
    float32 : bool
        ``omnihinf_real`` is ``float`` (microcontrollers with a single-precision FPU).
        The Riccati solve then runs on the state scaled by :func:`solve_scaling`;
        refused (``ConfigError``) when the scaled problem's condition number exceeds
        :data:`FLOAT32_COND_MAX` (:func:`check_float32`). The double build scales only
        where the unscaled problem's condition number exceeds :data:`DOUBLE_COND_MAX`
        (elsewhere it is the Python controller's arithmetic, step for step).
    noise : (float, float)
        Sensor standard deviations (m, rad) the filter is tuned for.
    theta : float
        The H-infinity filter's ``theta``.
    design : {"discrete", "continuous"}
        The controller design baked in (:mod:`omnihinf.control.sampled`): its weights,
        ``rho_min`` check and, for ``"discrete"``, the sampled game for ``dt``.

    Returns
    -------
    list of Path
        The files written.
    """
    params = RobotParams() if params is None else params
    form = check_form(form)
    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt: must be a positive number of seconds, got {dt!r}")
    model = OmniModel(params, form)
    design = check_design(design)
    w = user_weights(params, dt, form, r=r, rho=rho, design=design) or tune(
        params, dt, form, design=design
    )
    from omnihinf.control.hinf import check_rho

    check_rho(model, w, design, float(dt))
    filt = make_estimator("hinf", model, dt, tuple(noise), theta=theta)
    filt.reset(np.zeros(6))
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"out: cannot create {out} ({exc.strerror})") from None
    src = resources.files("omnihinf.core").joinpath("csrc")
    written = []
    for name in CORE_FILES:
        with resources.as_file(src.joinpath(name)) as f:
            shutil.copyfile(f, out / name)
        written.append(out / name)
    # what every translation unit must see alike: the real type, and whether the
    # sampled-data design is compiled in (a continuous-design build leaves it out)
    defines = [("OMNIHINF_FLOAT32", "--float32")] if float32 else []
    if w.design != "discrete":
        defines.append(("OMNIHINF_NO_DISCRETE", "--design continuous"))
    block = "".join(f"\n/* generated with {flag} */\n#define {name}\n" for name, flag in defines)
    (out / "oh_config.h").write_text(
        "/* omnihinf core: this export's build configuration (generated). */\n"
        "#ifndef OMNIHINF_OH_CONFIG_H\n#define OMNIHINF_OH_CONFIG_H\n"
        f"{block}#endif\n"
    )
    written.append(out / "oh_config.h")
    if float32:
        scale = solve_scaling(model, w)
        check_float32(model, w, scale)
    elif conditioning(model, w, np.ones(6))["worst"] > DOUBLE_COND_MAX:
        scale = solve_scaling(model, w)
    else:  # the build then runs the same arithmetic as the Python controller
        scale = np.ones(6)
    files = {"omnihinf_config.h": _config_header(model, w, filt, float(dt), float32, noise, scale)}
    for name in GENERATED[1:]:
        files[name] = _template(name)
    for name, text in files.items():
        (out / name).write_text(text)
        written.append(out / name)
    (out / "targets").mkdir(exist_ok=True)
    for name in TARGET_FILES:
        dest = out / "targets" / name
        dest.write_text(_template(f"targets/{name}"))
        written.append(dest)
    return written
