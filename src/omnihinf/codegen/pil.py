r"""Processor-in-the-loop: the generated code on an emulated Cortex-M, the plant on the host.

:func:`run_pil` writes the folder of ``omnihinf codegen`` for the robot, builds its
``targets/`` image for the target with ``arm-none-eabi-gcc`` and newlib
(``targets/Makefile``), boots it in QEMU and closes the loop every control period:

1. the host's plant (:class:`~omnihinf.sim.plants.AnalyticPlant`, RK4) gives the state,
   the seeded sensor the measurement ``y = [x, y, theta] + v``;
2. the target runs ``omnihinf_filter_update``, ``omnihinf_ctrl_step`` and
   ``omnihinf_filter_predict`` on ``y`` and the reference and returns the torques, the
   three statuses and the SysTick counts of the controller step and of the filter;
3. the plant advances one period with those torques.

The messages go over the semihosting console (``targets/pil_main.c``). QEMU runs with
``-icount shift=0``: its clock advances one nanosecond per executed instruction, so the
SysTick counts times the instructions per count (calibrated by the image on a loop of
known length) are the instructions the step executed (to the resolution of one count,
tens of instructions). The stack's high-water mark comes from the pattern the startup
code paints; flash and RAM from the ELF's sections.

The same loop runs on the host with the generated code built in double precision (the
*host double run*, the comparison of the tracking), and the target's inputs are replayed
through a host build of the target's precision (the torques of the same code on two
instruction sets).

Targets: ``cortex-m4f`` (QEMU ``mps2-an386``, single-precision FPU: a ``float32``
build) and ``cortex-m7`` (``mps2-an500``, double-precision FPU: a double build unless
``float32`` is asked for).
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from omnihinf.codegen.export import LIBRARY_SOURCES, generate
from omnihinf.codegen.hostlib import HostLib, ToolMissing, build_host
from omnihinf.errors import ConfigError, SimulationError

#: The Debian packages ``pil`` needs.
PACKAGES = "qemu-system-arm gcc-arm-none-eabi libnewlib-arm-none-eabi"


@dataclass(frozen=True)
class Target:
    """One emulated core: its QEMU machine, ``targets/Makefile`` goal and flags."""

    name: str
    machine: str
    goal: str
    cpu_flags: tuple[str, ...]
    double_fpu: bool


TARGETS = {
    "cortex-m4f": Target(
        "cortex-m4f",
        "mps2-an386",
        "m4f",
        ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"),
        False,
    ),
    "cortex-m7": Target(
        "cortex-m7",
        "mps2-an500",
        "m7",
        ("-mcpu=cortex-m7", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv5-d16"),
        True,
    ),
}


def get_target(name: str) -> Target:
    """The :class:`Target` called ``name``."""
    if name not in TARGETS:
        raise ConfigError(f"target: unknown {name!r}; use one of {', '.join(TARGETS)}")
    return TARGETS[name]


def check_tools() -> dict[str, str]:
    """Paths of ``qemu-system-arm``, ``arm-none-eabi-gcc`` and newlib, or raise ToolMissing."""
    tools = {t: shutil.which(t) for t in ("qemu-system-arm", "arm-none-eabi-gcc")}
    missing = [t for t, p in tools.items() if p is None]
    if not missing:
        r = subprocess.run(
            [str(tools["arm-none-eabi-gcc"]), "-print-file-name=libc_nano.a"],
            capture_output=True,
            text=True,
        )
        if not Path(r.stdout.strip()).is_absolute():
            missing.append("newlib (libc_nano.a)")
    if missing:
        raise ToolMissing(", ".join(missing), PACKAGES, "the processor-in-the-loop run")
    return {k: str(v) for k, v in tools.items()}


def build_image(folder, target: Target) -> Path:
    """``make -C folder/targets <goal>``: the PIL image (ELF) of ``folder`` for ``target``."""
    check_tools()
    tdir = Path(folder) / "targets"
    r = subprocess.run(["make", "-C", str(tdir), target.goal], capture_output=True, text=True)
    if r.returncode or "warning" in r.stderr.lower():
        raise SimulationError(f"target build failed:\n{r.stderr.strip()}")
    return tdir / f"pil_{target.goal}.elf"


def sizes(elf, folder, target: Target) -> dict:
    """Flash and RAM of the image (ELF sections) and of the library alone (objects)."""
    size = shutil.which("arm-none-eabi-size") or "arm-none-eabi-size"
    r = subprocess.run([size, "-A", str(elf)], capture_output=True, text=True, check=True)
    sec = {}
    for line in r.stdout.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sec[parts[0]] = int(parts[1])
    flash = sum(sec.get(s, 0) for s in (".text", ".ARM.exidx", ".data"))
    ram = sum(sec.get(s, 0) for s in (".data", ".bss", ".stack"))
    lib = library_sizes(folder, target, elf)
    return {
        "image_flash_bytes": flash,
        "image_ram_bytes": ram,
        "image_stack_reserved_bytes": sec.get(".stack", 0),
        **lib,
    }


def library_sizes(folder, target: Target, elf=None) -> dict:
    """Flash and static RAM of the library's objects, and its flash as linked in ``elf``.

    ``library_flash_bytes``: ``.text + .data`` of the library's objects compiled alone
    (every function, used or not); ``library_flash_linked_bytes``: the sizes of the
    library's symbols (functions, constants) in the image after ``--gc-sections`` (what
    the library occupies there; unnamed literal pools are not counted).
    """
    cc = check_tools()["arm-none-eabi-gcc"]
    folder = Path(folder)
    objdir = folder / "targets" / f"lib_{target.goal}"
    objdir.mkdir(exist_ok=True)
    flags = [*target.cpu_flags, "-std=c99", "-O2", "-ffunction-sections", "-fdata-sections"]
    objs = []
    for src in LIBRARY_SOURCES:
        obj = objdir / src.replace(".c", ".o")
        subprocess.run(
            [cc, *flags, "-I", str(folder), "-c", str(folder / src), "-o", str(obj)],
            check=True,
            capture_output=True,
        )
        objs.append(str(obj))
    size = shutil.which("arm-none-eabi-size") or "arm-none-eabi-size"
    r = subprocess.run([size, *objs], capture_output=True, text=True, check=True)
    rows = [line.split() for line in r.stdout.splitlines()[1:]]
    out = {
        "library_flash_bytes": sum(int(x[0]) + int(x[1]) for x in rows),
        "library_ram_static_bytes": sum(int(x[1]) + int(x[2]) for x in rows),
    }
    nm = shutil.which("arm-none-eabi-nm")
    if elf is not None and nm:
        flash_types = set("tTrRdD")
        names = set()
        for line in subprocess.run([nm, *objs], capture_output=True, text=True).stdout.splitlines():
            parts = line.split()
            if len(parts) == 3 and parts[1] in flash_types:
                names.add(parts[2])
        linked = 0
        sym = subprocess.run([nm, "-S", str(elf)], capture_output=True, text=True).stdout
        for line in sym.splitlines():
            parts = line.split()
            if len(parts) == 4 and parts[2] in flash_types and parts[3] in names:
                linked += int(parts[1], 16)
        out["library_flash_linked_bytes"] = linked
    return out


class QemuSession:
    """One QEMU process running a PIL image; :meth:`step` is one control period.

    Parameters
    ----------
    elf : path
        The image (``targets/pil_*.elf``).
    target : Target
    timeout : float
        Seconds to wait for the image's answer to one message.
    """

    def __init__(self, elf, target: Target, timeout: float = 30.0) -> None:
        qemu = check_tools()["qemu-system-arm"]
        self.cmd = [
            qemu,
            "-M",
            target.machine,
            "-display",
            "none",
            "-monitor",
            "none",
            "-serial",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
            "-icount",
            "shift=0",
            "-kernel",
            str(elf),
        ]
        self.timeout = timeout
        self.proc = subprocess.Popen(
            self.cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
        )
        head = self._read().split()
        if len(head) != 4 or head[0] != "ready":
            self.close()
            raise SimulationError(f"the target did not start (got {' '.join(head)!r})")
        self.real_bytes = int(head[1])
        self.dtype = np.dtype(np.float32 if self.real_bytes == 4 else np.float64)
        self.instructions_per_tick = int(head[2]) / int(head[3])

    def _read(self) -> str:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            err = self.proc.stderr.read() if self.proc.stderr else ""
            raise SimulationError(
                f"the target stopped (QEMU exit {self.proc.poll()}): {err.strip()[:200]}"
            )
        return line.strip()

    def _send(self, text: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def _hex(self, v) -> str:
        a = np.ascontiguousarray(v, dtype=self.dtype)
        width = 2 * self.dtype.itemsize
        ints = a.view(np.uint32 if self.dtype.itemsize == 4 else np.uint64)
        return " ".join(format(int(i), f"0{width}x") for i in ints)

    def _real(self, words) -> np.ndarray:
        ints = np.array([int(w, 16) for w in words], dtype=np.uint64)
        if self.dtype.itemsize == 4:
            return ints.astype(np.uint32).view(np.float32).astype(float)
        return ints.view(np.float64).astype(float)

    def init(self, x0) -> None:
        """Initialise the controller and the filter (at ``x0``) on the target."""
        self._send("i " + self._hex(x0))
        if self._read() != "ok":
            raise SimulationError("the target refused the initial state")

    def step(self, y, x_ref) -> tuple[np.ndarray, np.ndarray, tuple[int, int, int], int, int]:
        """One period: (u, x_hat, (ctrl, update, predict) statuses, ctrl and filter ticks)."""
        self._send("s " + self._hex(np.concatenate([y, x_ref])))
        w = self._read().split()
        if len(w) != 16 or w[0] != "u":
            raise SimulationError(f"unexpected answer from the target: {' '.join(w)!r}")
        st = (int(w[11]), int(w[12]), int(w[13]))
        return self._real(w[1:5]), self._real(w[5:11]), st, int(w[14]), int(w[15])

    def finish(self) -> dict:
        """End the run: the stack figures the image measured."""
        self._send("q")
        w = self._read().split()
        self.close()
        if len(w) != 3 or w[0] != "end":
            raise SimulationError(f"unexpected end message from the target: {' '.join(w)!r}")
        return {"stack_high_water_bytes": int(w[1]), "stack_api_bytes": int(w[2])}

    def close(self) -> None:
        """Stop QEMU (waits a moment for a clean exit first)."""
        if self.proc.poll() is None:
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            if f:
                f.close()


def host_loop(lib: HostLib, plant, sensor, ref, t, xr) -> dict:
    """The PIL loop with ``lib`` on the host in place of the target (same plant, sensor)."""
    sensor.reset()
    x = plant.reset(ref.initial_state())
    lib.reset(x)
    K = t.size
    X, XH, U, Y = (np.empty((K, n)) for n in (6, 6, 4, 3))
    errors = 0
    for k in range(K):
        X[k] = x
        Y[k] = y = sensor.measure(x)
        errors += lib.update(y) != 0
        XH[k] = lib.state()
        st, u = lib.step(XH[k], xr[k])
        errors += (st != 0) + (lib.predict(u) != 0)
        U[k] = u
        x = plant.advance(u, float(t[1] - t[0]) if K > 1 else 1.0)
    return {"x": X, "x_hat": XH, "u": U, "y": Y, "errors": errors, "x_final": x}


def target_loop(sess: QemuSession, plant, sensor, ref, xr, dt: float) -> dict:
    """The closed loop through the target: every period one :meth:`QemuSession.step`."""
    K = xr.shape[0]
    X, XH, U, Y = (np.empty((K, n)) for n in (6, 6, 4, 3))
    tc, tf = np.empty(K, dtype=np.int64), np.empty(K, dtype=np.int64)
    status = np.empty((K, 3), dtype=np.int64)
    sensor.reset()
    try:
        x = plant.reset(ref.initial_state())
        sess.init(x)
        for k in range(K):
            X[k] = x
            Y[k] = sensor.measure(x)
            U[k], XH[k], st, tc[k], tf[k] = sess.step(Y[k], xr[k])
            status[k] = st
            x = plant.advance(U[k], dt)
        stack = sess.finish()
    finally:
        sess.close()
    return {
        "x": X,
        "x_hat": XH,
        "u": U,
        "y": Y,
        "x_final": x,
        "status": status,
        "ticks_ctrl": tc,
        "ticks_filter": tf,
        "per_tick": sess.instructions_per_tick,
        "stack": stack,
    }


def replay(lib: HostLib, run: dict, xr) -> np.ndarray:
    """The torques of ``lib`` fed the measurements and references of ``run``."""
    lib.reset(run["x"][0])
    U = np.empty((xr.shape[0], 4))
    for k in range(xr.shape[0]):
        lib.update(run["y"][k])
        _, U[k] = lib.step(lib.state(), xr[k])
        lib.predict(U[k])
    return U


def _result(t, xr, run: dict, dt: float, u_max: float):
    from omnihinf.sim.simulate import SimResult

    z = np.zeros_like(xr)
    info = {"estimator": "hinf"}
    return SimResult(
        t, run["x"], xr, z, run["x_hat"], run["u"], run["u"], run["y"], np.zeros(t.size),
        run["x_final"], dt, u_max, info,
    )  # fmt: skip


def _torque_agreement(u_target, u_host, u_max: float) -> dict:
    """Worst per-step relative difference ``|u_t - u_h|_inf / |u_h|_inf`` (and absolute)."""
    diff = np.abs(u_target - u_host).max(axis=1)
    scale = np.maximum(np.abs(u_host).max(axis=1), 1e-6 * u_max)
    return {"max_rel": float((diff / scale).max()), "max_abs_Nm": float(diff.max())}


def _instructions(ticks, per_tick: float) -> dict:
    n = np.asarray(ticks, dtype=float) * per_tick
    warm = n[1:] if n.size > 1 else n
    return {
        "first": float(n[0]),
        "mean": float(n.mean()),
        "warm_mean": float(warm.mean()),
        "warm_median": float(np.median(warm)),
        "warm_p99": float(np.percentile(warm, 99)),
        "warm_max": float(warm.max()),
        "max": float(n.max()),
    }


def _pil_metrics(
    tgt: Target, run: dict, setup: dict, size: dict, U_same, host: dict, m: dict, hm: dict
) -> dict:
    """The target-specific entries of ``metrics.json`` (beside the tracking metrics)."""
    tr, U, status, u_max = run, run["u"], run["status"], setup["u_max"]
    names = {0: "ctrl", 1: "filter_update", 2: "filter_predict"}
    return {
        "target": tgt.name,
        "machine": f"qemu-system-arm -M {tgt.machine}",
        "precision": "float32" if setup["float32"] else "float64",
        "path": setup["path"],
        "dt": setup["dt"],
        "steps": setup["steps"],
        "seed": setup["seed"],
        "noise": list(setup["noise"]),
        "error_steps": {names[j]: int(np.count_nonzero(status[:, j])) for j in range(3)},
        "status_counts": {
            names[j]: {str(int(s)): int(np.sum(status[:, j] == s)) for s in np.unique(status[:, j])}
            for j in range(3)
        },
        "instruction_counting": (
            "qemu -icount shift=0 (one emulated nanosecond per instruction); SysTick "
            f"counts around each call x {tr['per_tick']:.4g} instructions "
            "per count (calibrated on a loop of known length in the image); resolution "
            "one count"
        ),
        "instructions_per_tick": tr["per_tick"],
        "instructions_ctrl_step": _instructions(tr["ticks_ctrl"], tr["per_tick"]),
        "instructions_filter_step": _instructions(tr["ticks_filter"], tr["per_tick"]),
        **tr["stack"],
        **size,
        "torques_vs_host_same_precision": _torque_agreement(U, U_same, u_max),
        "host_same_precision": "the target's y and x_ref replayed through the host build "
        "of the same folder",
        "host_double": {
            "rmse_pos": hm["rmse_pos"],
            "rmse_heading": hm["rmse_heading"],
            "errors": int(host["errors"]),
        },
        "rmse_pos_ratio_to_host_double": m["rmse_pos"] / hm["rmse_pos"],
        "torques_vs_host_double_run": _torque_agreement(U, host["u"], u_max),
    }


def run_pil(
    params,
    path: str,
    duration: float,
    target: str,
    out,
    dt: float = 1e-3,
    float32: bool | None = None,
    noise=None,
    seed: int = 0,
) -> dict:
    """Close the loop through the emulated ``target`` and write ``out/``.

    Parameters
    ----------
    params : RobotParams
        The robot (controller, filter and plant).
    path : str
        A built-in path name or a CSV reference (:func:`omnihinf.sim.references.get_reference`).
    duration : float
        Simulated seconds.
    target : {"cortex-m4f", "cortex-m7"}
    out : path
        Output folder: ``trajectory.csv``, ``metrics.json``, ``generated/`` (the code
        that ran, with its ``targets/`` image) and ``host_double/``.
    dt : float
        Control period, s.
    float32 : bool, optional
        Precision of the target's build (default: float32 on the Cortex-M4F, double on
        the Cortex-M7; a double build on the M4F runs in software floating point).
    noise : (float, float), optional
        Sensor standard deviations (m, rad), default that of ``simulate`` with an estimator.
    seed : int
        Seed of the sensor noise.

    Returns
    -------
    dict
        The metrics written to ``metrics.json``.
    """
    import json

    from omnihinf.estimation.filters import DEFAULT_NOISE
    from omnihinf.io import atomic_write_text
    from omnihinf.model.equations import OmniModel
    from omnihinf.sim.metrics import compute_metrics
    from omnihinf.sim.plants import AnalyticPlant
    from omnihinf.sim.references import get_reference
    from omnihinf.sim.sensors import Sensor
    from omnihinf.sim.trajio import write_trajectory

    tgt = get_target(target)
    check_tools()
    f32 = (not tgt.double_fpu) if float32 is None else bool(float32)
    noise = DEFAULT_NOISE if noise is None else tuple(noise)
    ref = get_reference(path)
    if not (np.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration: must be a positive number of seconds, got {duration!r}")
    K = int(round(duration / dt)) if dt > 0 else 0
    if K < 1:
        raise ConfigError(f"dt: must be positive and shorter than the run ({duration:g} s)")
    out = Path(out)
    gen = out / "generated"
    generate(gen, params, dt=dt, float32=f32, noise=noise)
    elf = build_image(gen, tgt)
    size = sizes(elf, gen, tgt)
    t = np.arange(K) * dt
    xr, _ = ref.sample(t)
    model = OmniModel(params, "rigid")
    pos_std, heading_std = float(noise[0]), float(noise[1])
    sensor = Sensor(pos_std, heading_std, seed)
    tr = target_loop(QemuSession(elf, tgt), AnalyticPlant(model), sensor, ref, xr, dt)
    U_same = replay(build_host(gen), tr, xr)
    # the host double run: the same loop, plant and sensor noise, the double build on the host
    hd = out / "host_double"
    generate(hd, params, dt=dt, float32=False, noise=noise)
    host = host_loop(build_host(hd), AnalyticPlant(model), sensor, ref, t, xr)
    res, hres = (_result(t, xr, d, dt, params.u_max) for d in (tr, host))
    m = compute_metrics(res)
    hm = compute_metrics(hres)
    for d in (m, hm):
        d.pop("step_time_us", None)
    setup = {
        "path": path,
        "dt": dt,
        "steps": K,
        "seed": seed,
        "noise": noise,
        "float32": f32,
        "u_max": params.u_max,
    }
    m.update(_pil_metrics(tgt, tr, setup, size, U_same, host, m, hm))
    write_trajectory(res, out / "trajectory.csv")
    atomic_write_text(out / "metrics.json", json.dumps(m, indent=2) + "\n")
    return m
