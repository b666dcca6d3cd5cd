r"""The description of one export: every value the generated folder bakes in, as one dict.

:func:`describe` turns the robot, period, design and options into the description:
the robot's parameters, the model form, ``dt``, the design, the controller's weights
(``Q``, ``r``, ``rho``), the filter's matrices and options, the precision, the state
scaling of the Riccati solve, the symbol prefix, the package version and a hash of the
core's C sources. :func:`omnihinf.codegen.export.write_export` renders every file of
the folder from it and writes it beside them as ``omnihinf_export.json``
(:data:`DESCRIPTION_FILE`), so a folder says what it was generated from, and
:func:`load_description` reads it back (rendering it again gives the same files).
"""

from __future__ import annotations

import hashlib
import json
import re
from importlib import resources
from pathlib import Path

import numpy as np

from omnihinf.codegen.scaling import (
    DOUBLE_COND_MAX,
    check_float32,
    conditioning,
    solve_scaling,
)
from omnihinf.control.sampled import DEFAULT_DESIGN, check_design
from omnihinf.control.tuning import tune, user_weights
from omnihinf.core import sources
from omnihinf.errors import ConfigError
from omnihinf.estimation.filters import DEFAULT_NOISE, DEFAULT_THETA, make_estimator
from omnihinf.model.equations import OmniModel, check_form
from omnihinf.model.params import RobotParams

#: The description's file name in the generated folder.
DESCRIPTION_FILE = "omnihinf_export.json"
#: Version of the description's layout.
FORMAT = 1
#: Default symbol prefix of the generated library.
DEFAULT_PREFIX = "omnihinf"
#: Core sources copied into the folder (the binding's loop and module stay behind;
#: ``oh_config.h`` is generated, not copied).
CORE_FILES = tuple(h for h in sources.HEADERS if h != "oh_config.h") + sources.LIBRARY
#: The robot's parameters baked in (``RobotParams`` fields, SI units).
ROBOT_KEYS = ("M", "J", "r", "d", "I", "Bv", "Bvn", "Bw", "Cv", "Cvn", "Cw", "u_max")
#: The keys of a description.
KEYS = (
    "format",
    "version",
    "core_sha256",
    "prefix",
    "robot",
    "model",
    "dt",
    "design",
    "weights",
    "filter",
    "float32",
    "scaling",
)
_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for "
    "goto if inline int long register restrict return short signed sizeof static struct "
    "switch typedef union unsigned void volatile while _Bool _Complex _Imaginary".split()
)
#: Longest prefix accepted (C99 guarantees 31 significant characters of an external
#: name; the longest generated one is the prefix plus 22 characters).
PREFIX_MAX = 24


def check_prefix(prefix) -> str:
    """``prefix`` if it can start the generated library's C names, else ``ConfigError``.

    A letter, then letters, digits or underscores, at most :data:`PREFIX_MAX`
    characters, not a C keyword.
    """
    if (
        not isinstance(prefix, str)
        or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", prefix)
        or prefix in _C_KEYWORDS
        or len(prefix) > PREFIX_MAX
    ):
        raise ConfigError(
            f"prefix: {prefix!r} is not a usable C name; use a letter, then letters, digits "
            f"or underscores, at most {PREFIX_MAX} characters (e.g. 'robot_a')"
        )
    return prefix


def core_sha256() -> str:
    """SHA-256 of the core's sources the folder copies (names and bytes, in order)."""
    h = hashlib.sha256()
    src = resources.files("omnihinf.core").joinpath("csrc")
    for name in CORE_FILES:
        h.update(name.encode() + b"\0" + src.joinpath(name).read_bytes())
    return h.hexdigest()


def package_version() -> str:
    """The installed package's version."""
    from omnihinf.provenance import package_version as version

    return version()


def _matrix(a) -> list:
    return np.asarray(a, dtype=float).tolist()


def _filter(model: OmniModel, dt: float, noise, theta: float) -> dict:
    filt = make_estimator("hinf", model, dt, tuple(noise), theta=theta)
    filt.reset(np.zeros(6))
    return {
        "noise": [float(v) for v in noise],
        "theta": float(filt.theta),
        "Q": _matrix(filt.Q),
        "W": _matrix(filt.W),
        "CtRiC": _matrix(filt.CtRiC),
        "R_inv": _matrix(filt.R_inv),
        "P0": _matrix(filt.P),
        "discretisation": str(filt.discretisation),
        "prediction": str(filt.prediction),
        "substeps": int(filt.substeps),
    }


def describe(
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
) -> dict:
    """The description of the export of ``params`` at ``dt`` (what the folder bakes in).

    Parameters are those of :func:`omnihinf.codegen.export.generate`.

    Returns
    -------
    dict
        JSON-ready: the keys of :data:`KEYS` (matrices as nested lists, SI units).
    """
    from omnihinf.control.hinf import check_rho

    params = RobotParams() if params is None else params
    form = check_form(form)
    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt: must be a positive number of seconds, got {dt!r}")
    prefix = check_prefix(prefix)
    model = OmniModel(params, form)
    design = check_design(design)
    w = user_weights(params, dt, form, r=r, rho=rho, design=design) or tune(
        params, dt, form, design=design
    )
    check_rho(model, w, design, float(dt))
    filt = _filter(model, float(dt), noise, theta)
    if float32:
        scale = solve_scaling(model, w)
        check_float32(model, w, scale)
    elif conditioning(model, w, np.ones(6))["worst"] > DOUBLE_COND_MAX:
        scale = solve_scaling(model, w)
    else:  # the build then runs the same arithmetic as the Python controller
        scale = np.ones(6)
    return {
        "format": FORMAT,
        "version": package_version(),
        "core_sha256": core_sha256(),
        "prefix": prefix,
        "robot": {k: float(getattr(params, k)) for k in ROBOT_KEYS},
        "model": {"form": model.form, "friction": model.friction, "eps": float(model.eps)},
        "dt": float(dt),
        "design": w.design,
        "weights": {"Q": _matrix(w.Q), "r": float(w.r), "rho": float(w.rho)},
        "filter": filt,
        "float32": bool(float32),
        "scaling": [float(v) for v in scale],
    }


_ROW = re.compile(r"\[\s+([^\[\]{}\"]*?)\s+\]")


def dumps(description: dict) -> str:
    """The description as the JSON text of :data:`DESCRIPTION_FILE` (a row per line)."""
    text = json.dumps(description, indent=2)
    text = _ROW.sub(lambda m: "[" + ", ".join(v.strip() for v in m.group(1).split(",")) + "]", text)
    return text + "\n"


def load_description(path) -> dict:
    """Read an ``omnihinf_export.json`` (a file, or the folder holding one) and check it.

    Raises ``ConfigError`` naming the missing key, or the format when it is not this
    version's.
    """
    path = Path(path)
    if path.is_dir():
        path = path / DESCRIPTION_FILE
    try:
        desc = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"description: cannot read {path} ({exc})") from None
    if not isinstance(desc, dict):
        raise ConfigError(f"description: {path} does not hold a JSON object")
    missing = [k for k in KEYS if k not in desc]
    if missing:
        raise ConfigError(f"description: {path} lacks {', '.join(missing)}; regenerate it")
    if desc["format"] != FORMAT:
        raise ConfigError(
            f"format: {path} has format {desc['format']!r}, this version reads {FORMAT}; "
            "regenerate it"
        )
    check_prefix(desc["prefix"])
    return desc
