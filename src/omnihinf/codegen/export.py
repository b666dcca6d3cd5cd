r"""Export the C core for a robot: ``omnihinf codegen``.

:func:`generate` writes a self-contained C99 folder: the core's sources (the same files
the Python binding compiles, ``omnihinf/core/csrc/``, copied unchanged), the files
rendered from the templates (``templates/``) and the export's description
(:mod:`omnihinf.codegen.description`) as ``omnihinf_export.json``: ``oh_config.h`` (the
core's build configuration: precision, design, the prefixed names of the core's
functions), ``omnihinf_config.h`` with the robot's parameters, the period, the
controller's weights and the filter's matrices and options baked in as constants, the
public header ``omnihinf.h``, its implementation ``omnihinf.c``, an ``example_main.c``
that closes a loop on the built-in RK4 plant and prints the tracking RMSE and the step
time, a ``Makefile`` and a ``CMakeLists.txt`` (their source lists from
:mod:`omnihinf.core.sources`), a README and ``targets/``: bare-metal mains for the QEMU
MPS2 boards (what ``omnihinf pil`` runs, :mod:`omnihinf.codegen.pil`) and skeletons for
an STM32F4 and a Teensy 4.x. Every rendered file starts with a comment naming the
package version and the core's hash.

With ``float32=True`` the Riccati solve runs on the state scaled by
:func:`~omnihinf.codegen.scaling.solve_scaling` (baked in as ``OMNIHINF_SCALE``), so that
single precision holds across robots; a robot whose scaled problem is still
ill-conditioned is refused (:func:`~omnihinf.codegen.scaling.check_float32`).

The API (``omnihinf_real`` is ``double``, or ``float`` with ``float32=True``; with
``prefix="robot_a"`` every ``omnihinf_`` below is ``robot_a_``, every ``OMNIHINF_``
constant ``ROBOT_A_`` and the core's ``oh_*`` functions ``robot_a_oh_*``, so that
several exports link into one program)::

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
continuous-time law); the filter is :func:`~omnihinf.estimation.filters.make_estimator`
``("hinf", ...)`` for the given sensor noise, starting from its default ``P0``.
"""

from __future__ import annotations

import re
import shutil
from importlib import resources
from pathlib import Path

import numpy as np

from omnihinf.codegen.description import (
    CORE_FILES,
    DEFAULT_PREFIX,
    DESCRIPTION_FILE,
    core_sha256,
    describe,
    dumps,
)
from omnihinf.codegen.render import render_file
from omnihinf.control.sampled import DEFAULT_DESIGN
from omnihinf.core import sources
from omnihinf.errors import ConfigError
from omnihinf.estimation.filters import DEFAULT_NOISE, DEFAULT_THETA
from omnihinf.model.params import RobotParams

#: The C files of the library in the generated folder (the core's and the API's).
LIBRARY_SOURCES = sources.LIBRARY + sources.EXPORT
#: Files rendered from the templates besides ``targets/``.
GENERATED = (
    "oh_config.h",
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
_FUNCTION = re.compile(r"\b(oh_[a-z0-9_]+)\s*\(")
_MACRO = re.compile(r"^\s*#\s*define\s+(oh_[a-z0-9_]+)", re.M)


def core_symbols() -> tuple[str, ...]:
    """The core's function names, sorted: every ``oh_*`` name called in its headers.

    Lower-case macros of the headers are left out (they are no symbols).
    """
    src = resources.files("omnihinf.core").joinpath("csrc")
    names: set[str] = set()
    macros: set[str] = set()
    for h in sources.HEADERS:
        text = src.joinpath(h).read_text()
        names.update(_FUNCTION.findall(text))
        macros.update(_MACRO.findall(text))
    return tuple(sorted(names - macros))


def _num(v: float, float32: bool) -> str:
    v = float(v)
    if not np.isfinite(v):
        raise ConfigError(f"codegen: a baked-in value is not finite ({v!r})")
    text = f"{v:.17g}"
    if "e" not in text and "." not in text and "n" not in text:
        text += ".0"
    return f"OH_R({text})" if float32 else text


def _array(a, float32: bool) -> str:
    return "{" + ", ".join(_num(v, float32) for v in np.asarray(a, dtype=float).ravel()) + "}"


def context(desc: dict) -> dict:
    """The templates' values for the description ``desc`` (numbers as C literals)."""
    f32 = bool(desc["float32"])
    model, filt, w = desc["model"], desc["filter"], desc["weights"]
    ctx = {
        "STAMP": f"Generated by omnihinf {desc['version']} (omnihinf codegen; core sources "
        f"sha256 {desc['core_sha256'][:16]}; {DESCRIPTION_FILE}); regenerate, do not edit.",
        "prefix": desc["prefix"],
        "PREFIX": desc["prefix"].upper(),
        "SOURCES": " ".join(LIBRARY_SOURCES),
        "float32": f32,
        "float32_flag": int(f32),
        "no_discrete": desc["design"] != "discrete",
        "core_symbols": core_symbols(),
        "form": model["form"],
        "friction": model["friction"],
        "eps": _num(model["eps"], f32),
        "paper": _num(1.0 if model["form"] == "paper" else 0.0, f32),
        "smooth": _num(1.0 if model["friction"] == "tanh" else 0.0, f32),
        "dt": _num(desc["dt"], f32),
        "design": desc["design"],
        "design_flag": _num(1.0 if desc["design"] == "discrete" else 0.0, f32),
        "r_weight": _num(w["r"], f32),
        "rho": _num(w["rho"], f32),
        "Q": _array(w["Q"], f32),
        "scaling": _array(desc["scaling"], f32),
        "noise_pos": f"{filt['noise'][0]:g}",
        "noise_heading": f"{filt['noise'][1]:g}",
        "theta_text": f"{filt['theta']:g}",
        "theta": _num(filt["theta"], f32),
        "discretisation": filt["discretisation"],
        "prediction": filt["prediction"],
        "zoh": int(filt["discretisation"] == "zoh"),
        "extended": int(filt["prediction"] == "extended"),
        "substeps": int(filt["substeps"]),
    }
    ctx.update({k: _num(v, f32) for k, v in desc["robot"].items()})
    ctx.update({f"filter_{k}": _array(filt[k], f32) for k in ("Q", "W", "CtRiC", "R_inv", "P0")})
    return ctx


def render_export(desc: dict) -> dict[str, str]:
    """Every rendered file of the folder of ``desc``: ``{relative path: text}``."""
    ctx = context(desc)
    names = GENERATED + tuple(f"targets/{n}" for n in TARGET_FILES)
    return {name: render_file(name, ctx) for name in names}


def write_export(desc: dict, out) -> list[Path]:
    """Write the folder of the description ``desc`` into ``out``; the files written.

    The core's sources are copied, every other file rendered from ``desc``, and ``desc``
    written as ``omnihinf_export.json``. ``desc`` must be made for the core this package
    ships (its ``core_sha256``), else ``ConfigError``.
    """
    if desc["core_sha256"] != core_sha256():
        raise ConfigError(
            f"core_sha256: the description was made for other core sources (omnihinf "
            f"{desc['version']}); describe the robot again with this version"
        )
    files = render_export(desc)  # render everything before writing anything
    out = Path(out)
    try:
        (out / "targets").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"out: cannot create {out} ({exc.strerror})") from None
    src = resources.files("omnihinf.core").joinpath("csrc")
    written = []
    for name in CORE_FILES:
        with resources.as_file(src.joinpath(name)) as f:
            shutil.copyfile(f, out / name)
        written.append(out / name)
    for name, text in files.items():
        (out / name).write_text(text)
        written.append(out / name)
    (out / DESCRIPTION_FILE).write_text(dumps(desc))
    written.append(out / DESCRIPTION_FILE)
    return written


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
    prefix: str = DEFAULT_PREFIX,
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
        The Riccati solve then runs on the state scaled by
        :func:`~omnihinf.codegen.scaling.solve_scaling`; refused (``ConfigError``) when the
        scaled problem's condition number exceeds
        :data:`~omnihinf.codegen.scaling.FLOAT32_COND_MAX`. The double build scales only
        where the unscaled problem's condition number exceeds
        :data:`~omnihinf.codegen.scaling.DOUBLE_COND_MAX` (elsewhere it is the Python
        controller's arithmetic, step for step).
    noise : (float, float)
        Sensor standard deviations (m, rad) the filter is tuned for.
    theta : float
        The H-infinity filter's ``theta``.
    design : {"discrete", "continuous"}
        The controller design baked in (:mod:`omnihinf.control.sampled`): its weights,
        ``rho_min`` check and, for ``"discrete"``, the sampled game for ``dt``.
    prefix : str
        Start of every external name of the generated library (a C identifier): the
        API's ``<prefix>_*``, its constants ``<PREFIX>_*`` and the core's functions
        ``<prefix>_oh_*``.

    Returns
    -------
    list of Path
        The files written.
    """
    desc = describe(params, dt, form, rho, r, float32, noise, theta, design, prefix)
    return write_export(desc, out)
