r"""The compiled C core (``csrc/``) and its binding (``omnihinf._core``).

The C99 core holds the model, its linearisation, the RK4 plant, the warm-started
Newton-Kleinman H-infinity Riccati solve with its LAPACK-free cold solve (matrix sign
function), the controller step and the H-infinity Kalman filter; ``omnihinf codegen``
exports the same sources for a robot. The NumPy modules (:mod:`omnihinf.model.equations`,
:mod:`omnihinf.model.linearisation`, :mod:`omnihinf.riccati`, :mod:`omnihinf.estimation.filters`)
stay the readable reference the tests check the core against.

Every C object (controller, filter, robot of the closed loop) lives in a float64 array
owned by Python; :data:`LAYOUT` gives its size and the byte offsets of its fields, read
from the compiled structs (``offsetof``): the field lists of ``csrc/oh_fields.h`` declare
the structs and the binding reports every field's offset, size and type from the same
lists (:data:`STRUCTS`), so the layout has one source.

Without the extension (a platform where it could not be compiled, or
``OMNIHINF_NO_CORE=1`` in the environment) :data:`HAVE_CORE` is ``False``, one
:class:`CoreMissingWarning` is issued at import and every caller uses the NumPy path
(:func:`omnihinf.sim.batch.simulate_batch` then runs the robots one by one).
"""

from __future__ import annotations

import os
import warnings
from typing import Any, NamedTuple

import numpy as np

# the extension has no type information: its functions are typed as Any
_core: Any
if os.environ.get("OMNIHINF_NO_CORE") == "1":  # run the NumPy path on purpose (tests)
    _core = None
    _IMPORT_ERROR = "disabled by OMNIHINF_NO_CORE=1"
else:
    try:
        from omnihinf import _core  # type: ignore[attr-defined,no-redef]  # untyped extension
    except ImportError as _exc:  # pragma: no cover - depends on the build
        _core = None
        _IMPORT_ERROR = str(_exc)
    else:
        _IMPORT_ERROR = ""


class CoreMissingWarning(RuntimeWarning):
    """The compiled core is not available: omnihinf runs on the (slower) NumPy path."""


HAVE_CORE = _core is not None
if not HAVE_CORE:  # pragma: no cover - depends on the build
    warnings.warn(
        "omnihinf: the compiled C core (omnihinf._core) is not available "
        f"({_IMPORT_ERROR}); running on the NumPy reference path, much slower "
        "per step. Reinstall with a C compiler present to build it.",
        CoreMissingWarning,
        stacklevel=2,
    )

#: Status codes of the core (``oh_core.h``).
OK, ERR_NONFINITE, ERR_MAXITER, ERR_NOT_POSDEF, ERR_RESIDUAL = 0, -1, -2, -3, -4
ERR_UNSTABLE, ERR_SINGULAR, ERR_NO_GAIN, ERR_INFEASIBLE, WARN_THETA = -5, -6, -7, -8, 1
ERR_CONCAVE = -10  # -9 is the exported API's OMNIHINF_ERR_ARG
STATUS = {
    OK: "ok",
    ERR_NONFINITE: "input not finite",
    ERR_MAXITER: "iteration cap hit",
    ERR_NOT_POSDEF: "P not positive definite",
    ERR_RESIDUAL: "residual too large",
    ERR_UNSTABLE: "A - S P not Hurwitz",
    ERR_SINGULAR: "singular linear system",
    ERR_NO_GAIN: "no Riccati solution yet",
    ERR_INFEASIBLE: "filter infeasible",
    ERR_CONCAVE: "rho^2 dt I - Gamma'P Gamma not positive definite",
    WARN_THETA: "theta reduced",
}


class Field(NamedTuple):
    """One member of a C struct, as the binding reports it from ``oh_fields.h``."""

    name: str
    offset: int  # bytes from the start of the struct
    size: int  # bytes
    type: str  # "oh_real", "int" or the name of a nested struct
    length: int  # elements (1 for a scalar or a nested struct)


def _fields(raw: dict) -> dict[str, tuple[int, dict[str, Field]]]:
    """Struct name -> (size, fields by name) from ``_core.layout()``."""
    return {
        k: (v[0], {f[0]: Field(*f) for f in v[1]}) for k, v in raw.items() if isinstance(v, tuple)
    }


#: The structs whose fields :data:`LAYOUT` lists under their owner (the parts of an object).
_PARTS = ("oh_ctrl_state", "oh_ctrl_cache", "oh_ctrl_scratch", "oh_ctrl_stats")


def _flat(structs: dict[str, tuple[int, dict[str, Field]]], counters: dict) -> dict[str, int]:
    """The flat table of :data:`LAYOUT`: ``"kind_size"`` and ``"kind.field"`` offsets.

    A controller's and a filter's ``cfg`` and ``ws`` fields are listed under the object,
    through the controller's ``state``, ``cache``, ``scratch`` and ``stats`` parts
    (``"ctrl.P"`` is ``oh_ctrl.ws.state.P``); ``"kind.counters"`` is the first counter of
    the group the binding names.
    """
    out: dict[str, int] = {}

    def add(kind: str, base: int, fields: dict[str, Field]) -> None:
        for f in fields.values():
            out[f"{kind}.{f.name}"] = base + f.offset
            if f.type in _PARTS:
                add(kind, base + f.offset, structs[f.type][1])

    for kind, struct, parts in (
        ("model", "oh_model", None),
        ("ctrl", "oh_ctrl", ("cfg", "ws")),
        ("filter", "oh_filter", ("cfg", "ws")),
        ("late", "oh_late", None),
        ("actuator", "oh_actuator", None),
        ("robot", "oh_robot", None),
    ):
        size, fields = structs[struct]
        out[f"{kind}_size"] = size
        if parts:
            for part in parts:
                add(kind, fields[part].offset, structs[fields[part].type][1])
        else:
            add(kind, 0, fields)
        if kind in counters:
            out[f"{kind}.counters"] = out[f"{kind}.{counters[kind][0]}"]
    out["robot.filter"] = out["robot.filt"]
    out["robot.lat"] = out["robot.lat_md"]  # md, age, horizon, jitter, comp, delta
    return out


_RAW: dict = _core.layout() if HAVE_CORE else {}
#: Every C struct of ``oh_fields.h``: name -> (size in bytes, fields by name).
STRUCTS: dict[str, tuple[int, dict[str, Field]]] = _fields(_RAW)
_COUNTERS: dict[str, tuple[str, ...]] = _RAW.get("counters", {})
#: Sizes (bytes) and field offsets (bytes) of the C structs, flat (``"ctrl.P"``,
#: ``"robot_size"``), generated from :data:`STRUCTS`.
LAYOUT: dict[str, int] = (
    {"real_size": _RAW["real_size"], **_flat(STRUCTS, _COUNTERS)} if HAVE_CORE else {}
)
#: Bytes of a C ``int`` (the counters' and flags' type).
INT_SIZE = np.dtype(np.intc).itemsize
#: Order of the controller's counters at ``ctrl.counters``.
CTRL_COUNTERS: tuple[str, ...] = _COUNTERS.get("ctrl", ())
#: The filter's counters at ``filter.counters``.
FILTER_COUNTERS: tuple[str, ...] = _COUNTERS.get("filter", ())
#: Late-measurement counters of a robot's filter history (``late.counters``).
LATE_COUNTERS: tuple[str, ...] = _COUNTERS.get("late", ())
#: Loop options (``oh_loop.h``).
OPT_DIST, OPT_SENSOR, OPT_FILTER, OPT_STORE_X, OPT_STORE_ALL, OPT_TIMING, OPT_SUBSTEPS = range(7)
OPT_LATENCY = 7
OPT_END = 8
#: Robot status in the closed loop.
LOOP_RUN, LOOP_DIVERGED, LOOP_NO_GAIN = 0, 1, 2
#: Model block: physical parameters (in :class:`~omnihinf.model.params.RobotParams`'
#: order), derived ones, eps, paper, smooth (reals), in the struct's order.
MODEL_FIELDS: tuple[str, ...] = tuple(STRUCTS["oh_model"][1]) if HAVE_CORE else ()
#: How many of :data:`MODEL_FIELDS` are physical parameters (``M`` .. ``Cw``).
N_PHYSICAL = 11


def new(kind: str, n: int | None = None) -> np.ndarray:
    """A zeroed float64 buffer for one or ``n`` stacked C objects of ``kind``.

    A zeroed float64 buffer for one (``n=None``) or ``n`` stacked C objects of ``kind`` (``"ctrl"``,
    ``"filter"``, ``"robot"``, ``"model"``).
    """
    size = LAYOUT[f"{kind}_size"]
    if size % 8:
        raise RuntimeError(f"{kind}: struct size {size} is not a multiple of 8")
    return np.zeros(size // 8 if n is None else (n, size // 8))


def view(buf: np.ndarray, key: str, shape=(), base: int = 0) -> np.ndarray:
    """Float64 view of field ``key`` of the object at byte ``base`` of ``buf``.

    ``key`` is a field of :data:`LAYOUT`, e.g. ``"ctrl.P"``.
    """
    off = base + LAYOUT[key]
    if off % 8:
        raise RuntimeError(f"{key}: offset {off} is not 8-byte aligned")
    n = int(np.prod(shape)) if shape else 1
    v = buf.reshape(-1)[off // 8 : off // 8 + n]
    return v.reshape(shape) if shape else v


def counters(buf: np.ndarray, kind: str, base: int = 0) -> np.ndarray:
    """Integer view of the counters of the ``kind`` object at byte ``base`` of ``buf``.

    ``kind``: ``"ctrl"``, ``"filter"`` or ``"late"`` (:data:`CTRL_COUNTERS`,
    :data:`FILTER_COUNTERS`, :data:`LATE_COUNTERS`); a 2-D ``buf`` (one object per row)
    gives one row of counters per object.
    """
    names = _COUNTERS[kind]
    off = base + LAYOUT[f"{kind}.counters"]
    if off % INT_SIZE:
        raise RuntimeError(f"{kind}.counters: offset {off} is not int-aligned")
    v = buf.view(np.intc)
    o = off // INT_SIZE
    return v[..., o : o + len(names)]


def model_block(model) -> np.ndarray:
    """The ``oh_model`` values of an :class:`~omnihinf.model.equations.OmniModel`.

    Float64 vector; the derived entries computed by the core's ``oh_model_derive``.
    """
    p = model.params
    v = np.zeros(LAYOUT["model_size"] // 8)
    values = {name: getattr(p, name) for name in MODEL_FIELDS[:N_PHYSICAL]}
    values.update(
        eps=float(model.eps),
        paper=1.0 if model.form == "paper" else 0.0,
        smooth=1.0 if model.friction == "tanh" else 0.0,
    )
    for name, val in values.items():
        v[MODEL_FIELDS.index(name)] = val
    _core.model_derive(v)  # the derived entries iM, iJ, k, kw
    return v


def set_model(buf: np.ndarray, key: str, model, base: int = 0) -> None:
    """Write ``model`` into the ``oh_model`` field ``key`` of ``buf``."""
    blk = model_block(model)
    view(buf, key, (blk.size,), base)[:] = blk


class CtrlBuffer:
    """One ``oh_ctrl`` in a float64 array with named views.

    :class:`~omnihinf.control.HInfController`.
    """

    def __init__(self, buf: np.ndarray | None = None) -> None:
        self.buf = new("ctrl") if buf is None else buf
        _core.ctrl_defaults(self.buf)
        _core.ctrl_reset(self.buf)
        b = self.buf
        self.Q = view(b, "ctrl.Q", (6, 6))
        self.P = view(b, "ctrl.P", (6, 6))
        self.K = view(b, "ctrl.K", (4, 6))
        self.A = view(b, "ctrl.A", (6, 6))
        self.B = view(b, "ctrl.B", (6, 4))
        self.S = view(b, "ctrl.S", (6, 6))
        self.u = view(b, "ctrl.u", (4,))
        self.u_last = view(b, "ctrl.u_last", (4,))
        self.mask = view(b, "ctrl.mask", (4,))
        self.counters = counters(b, "ctrl")
        self.factored = np.ndarray((), dtype=np.int32, buffer=b, offset=LAYOUT["ctrl.factored"])

    def configure(
        self,
        model,
        Q,
        r: float,
        rho: float,
        ulim: float = np.inf,
        dt: float = 1e-3,
        design: str = "continuous",
    ) -> None:
        """Write the internal model, weights, output clip, period and design.

        ``design``: ``"continuous"`` (the paper's law) or ``"discrete"`` (the sampled game
        of ``oh_dare.c`` for the period ``dt``).
        """
        set_model(self.buf, "ctrl.model", model)
        self.Q[:] = np.asarray(Q, dtype=float)
        view(self.buf, "ctrl.r")[0] = float(r)
        view(self.buf, "ctrl.rho")[0] = float(rho)
        view(self.buf, "ctrl.dt")[0] = float(dt)
        view(self.buf, "ctrl.design")[0] = 1.0 if design == "discrete" else 0.0
        self.set_ulim(ulim)

    def set_ulim(self, ulim: float) -> None:
        """Clip of the returned torque (``inf``: none)."""
        view(self.buf, "ctrl.ulim")[0] = min(float(ulim), 1e300)

    def counter(self, name: str) -> int:
        """One of :data:`CTRL_COUNTERS`."""
        return int(self.counters[CTRL_COUNTERS.index(name)])


FILTER_OUT = {
    "x": (6,),
    "P": (6, 6),
    "x_prior": (6,),
    "P_prior": (6, 6),
    "P_upd": (6, 6),
    "x_post": (6,),
    "P_post": (6, 6),
    "F": (6, 6),
    "K": (6, 3),
    "nu": (3,),
}


class FilterBuffer:
    """One ``oh_filter`` in a float64 array with named views.

    :class:`~omnihinf.estimation.filters.HInfKalmanFilter` and the EKF's prediction.
    """

    def __init__(self, buf: np.ndarray | None = None, base: int = 0) -> None:
        self.buf = new("filter") if buf is None else buf
        self.base = base
        self.v = {k: view(self.buf, "filter." + k, s, base) for k, s in FILTER_OUT.items()}
        self.theta_used = view(self.buf, "filter.theta_used", (1,), base)
        self.counters = counters(self.buf, "filter", base)

    def configure(
        self,
        model,
        Q,
        W,
        CtRiC,
        R_inv,
        theta: float,
        dt: float,
        zoh: bool,
        extended: bool,
        substeps: int,
    ) -> None:
        """Write the filter's model, matrices and options."""
        b, o = self.buf, self.base
        set_model(b, "filter.model", model, o)
        view(b, "filter.Q", (6, 6), o)[:] = Q
        view(b, "filter.W", (6, 6), o)[:] = W
        view(b, "filter.CtRiC", (6, 6), o)[:] = CtRiC
        view(b, "filter.Rinv", (3, 3), o)[:] = R_inv
        view(b, "filter.theta", (5,), o)[:] = [
            theta,
            dt,
            float(zoh),
            float(extended),
            float(substeps),
        ]
