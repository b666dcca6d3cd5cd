"""The generated C library on the host, through :mod:`ctypes`.

:func:`build_host` compiles a folder written by :func:`omnihinf.codegen.export.generate`
into a shared library with the host's C compiler (strict C99, warnings are errors) and
returns a :class:`HostLib`: the exported API (controller, filter, plant) on NumPy
arrays, in the precision the folder was generated with. It is the host side of
``omnihinf pil`` (the same code as the target's, on the host's instruction set) and
what the tests drive step by step against the Python controller and filter.
"""

from __future__ import annotations

import ctypes
import hashlib
import shutil
import subprocess
from pathlib import Path

import numpy as np

from omnihinf.codegen.description import DESCRIPTION_FILE, load_description
from omnihinf.codegen.export import LIBRARY_SOURCES
from omnihinf.errors import ConfigError, DependencyNotInstalled

#: Flags of the host build (the generated Makefile's).
STRICT = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic")


class ToolMissing(DependencyNotInstalled):
    """A system tool is missing; the message names the Debian packages (exit 4).

    Parameters
    ----------
    tools : str
        The programs looked for.
    packages : str
        The Debian packages that install them.
    what : str
        What needs them.
    """

    def __init__(self, tools: str, packages: str, what: str) -> None:
        self.module, self.extra = tools, ""
        ImportError.__init__(
            self,
            f"{what} needs {tools}, which {'are' if ',' in tools else 'is'} not installed; "
            "install the Debian "
            f"packages: apt-get install {packages}",
            name=tools,
        )


def host_compiler() -> str:
    """The host C compiler (``gcc`` or ``cc``), or raise :class:`ToolMissing`."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        raise ToolMissing("gcc", "gcc", "the host build of the generated C code")
    return cc


def build_host(folder, name: str | None = None) -> HostLib:
    """Compile the generated ``folder`` into ``folder/name`` and load it.

    Parameters
    ----------
    folder : str or Path
        A folder written by :func:`omnihinf.codegen.export.generate`.
    name : str, optional
        File name of the shared library; default ``libomnihinf-<digest>.so`` with the
        digest of the sources, so that a process never reuses a library of other
        sources loaded from the same path (the dynamic loader keeps the first one).

    Returns
    -------
    HostLib
    """
    folder = Path(folder)
    if not (folder / DESCRIPTION_FILE).exists():
        raise ConfigError(f"folder: {folder} holds no generated {DESCRIPTION_FILE}")
    desc = load_description(folder)
    if name is None:
        h = hashlib.sha256()
        for f in sorted(folder.glob("*.[ch]")):
            h.update(f.name.encode() + b"\0" + f.read_bytes())
        name = f"lib{desc['prefix']}-{h.hexdigest()[:16]}.so"
    cmd = [host_compiler(), *STRICT, "-fPIC", "-shared", "-o", name, *LIBRARY_SOURCES, "-lm"]
    r = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
    if r.returncode or r.stderr.strip():
        raise RuntimeError(f"host build of {folder} failed or warned:\n{r.stderr}")
    return HostLib(folder / name, bool(desc["float32"]), desc["prefix"])


class HostLib:
    """The generated API of one shared library on NumPy arrays.

    Parameters
    ----------
    path : path
        The shared library.
    float32 : bool
        ``omnihinf_real`` is ``float``.
    prefix : str
        The library's symbol prefix (``omnihinf``: ``omnihinf_ctrl_step`` and so on).

    Attributes
    ----------
    dtype : numpy dtype
        ``float32`` or ``float64``, the library's ``omnihinf_real``.
    dll : ctypes.CDLL
        The library; :meth:`fn` gives its functions by their unprefixed names.
    """

    def __init__(self, path, float32: bool, prefix: str = "omnihinf") -> None:
        self.dll = ctypes.CDLL(str(path))
        self.prefix = prefix
        self.dtype = np.dtype(np.float32 if float32 else np.float64)
        real = ctypes.c_float if float32 else ctypes.c_double
        vp = ctypes.c_void_p
        for fn in ("ctrl_size", "filter_size"):
            self.fn(fn).restype = ctypes.c_size_t
        sig = {
            "ctrl_init": [vp],
            "ctrl_step": [vp, vp, vp, vp],
            "ctrl_applied": [vp, vp],
            "filter_init": [vp, vp],
            "filter_update": [vp, vp],
            "filter_predict": [vp, vp],
            "filter_state": [vp, vp],
            "plant_step": [vp, vp, real],
        }
        for fn, args in sig.items():
            self.fn(fn).argtypes = args
        self.ctrl = ctypes.create_string_buffer(self.fn("ctrl_size")())
        self.filt = ctypes.create_string_buffer(self.fn("filter_size")())
        self.reset()

    def fn(self, name: str):
        """The library's function ``<prefix>_<name>`` (e.g. ``fn("ctrl_step")``)."""
        return getattr(self.dll, f"{self.prefix}_{name}")

    def arr(self, a) -> np.ndarray:
        """``a`` as a contiguous array of the library's real type."""
        return np.ascontiguousarray(a, dtype=self.dtype)

    def reset(self, x0=None) -> None:
        """Initialise the controller, and the filter at ``x0`` (default: zeros)."""
        if self.fn("ctrl_init")(self.ctrl) != 0:
            raise RuntimeError(f"{self.prefix}_ctrl_init failed")
        x0 = self.arr(np.zeros(6) if x0 is None else x0)
        st = self.fn("filter_init")(self.filt, x0.ctypes.data)
        if st != 0:
            raise ConfigError(f"x0: the filter refused the initial state (status {st})")

    def step(self, x_hat, x_ref) -> tuple[int, np.ndarray]:
        """``omnihinf_ctrl_step``: (status, the four torques as float64)."""
        xh, xr, u = self.arr(x_hat), self.arr(x_ref), np.zeros(4, self.dtype)
        st = self.fn("ctrl_step")(self.ctrl, xh.ctypes.data, xr.ctypes.data, u.ctypes.data)
        return int(st), u.astype(float)

    def applied(self, u) -> None:
        """``omnihinf_ctrl_applied``."""
        self.fn("ctrl_applied")(self.ctrl, self.arr(u).ctypes.data)

    def update(self, y) -> int:
        """``omnihinf_filter_update`` with ``y = [x, y, theta]``; the status."""
        return int(self.fn("filter_update")(self.filt, self.arr(y).ctypes.data))

    def predict(self, u) -> int:
        """``omnihinf_filter_predict`` over one period with ``u``; the status."""
        return int(self.fn("filter_predict")(self.filt, self.arr(u).ctypes.data))

    def state(self) -> np.ndarray:
        """``omnihinf_filter_state`` as float64."""
        x = np.zeros(6, self.dtype)
        self.fn("filter_state")(self.filt, x.ctypes.data)
        return x.astype(float)

    def plant_step(self, x, u, dt: float) -> np.ndarray:
        """``omnihinf_plant_step``: the state after ``dt`` with ``u`` held (float64)."""
        xs, us = self.arr(x).copy(), self.arr(u)
        self.fn("plant_step")(xs.ctypes.data, us.ctypes.data, dt)
        return xs.astype(float)
