"""The C structs' layout as Python sees it: one source (``csrc/oh_fields.h``).

The binding reports every field's offset, size and type from the X-macro lists that
declare the structs; these tests rebuild each struct with :mod:`ctypes` from that report
(the platform's C layout rules, computed independently of the compiler's ``offsetof``)
and check that the offsets, sizes and types agree, that the flat :data:`LAYOUT` and the
named views follow them, and that the model block keeps ``RobotParams``' order.
"""

from __future__ import annotations

import ctypes
import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from omnihinf import core as C
from omnihinf.model.params import RobotParams

pytestmark = pytest.mark.skipif(not C.HAVE_CORE, reason="the compiled core is not built")

CSRC = Path(C.__file__).parent / "csrc"


def _ctype(name: str, cache: dict):
    if name == "oh_real":
        return ctypes.c_double if C.LAYOUT["real_size"] == 8 else ctypes.c_float
    if name == "int":
        return ctypes.c_int
    if name not in cache:
        fields = C.STRUCTS[name][1].values()
        cache[name] = type(
            name,
            (ctypes.Structure,),
            {
                "_fields_": [
                    (
                        f.name,
                        _ctype(f.type, cache) * f.length
                        if f.type in ("oh_real", "int") and f.length > 1
                        else _ctype(f.type, cache),
                    )
                    for f in fields
                ]
            },
        )
    return cache[name]


@pytest.mark.parametrize("struct", sorted(C.STRUCTS))
def test_every_field_offset_size_and_type_agree_with_ctypes(struct):
    """ctypes, laying the reported fields out by the C rules, finds every offset, every
    size and the struct's size the compiler reported (a field of another type, a
    missing or reordered field, or a wrong count fails here)."""
    size, fields = C.STRUCTS[struct]
    ct = _ctype(struct, {})
    assert ctypes.sizeof(ct) == size
    for f in fields.values():
        member = getattr(ct, f.name)
        assert (member.offset, member.size) == (f.offset, f.size), f.name
        elem = {"oh_real": C.LAYOUT["real_size"], "int": ctypes.sizeof(ctypes.c_int)}
        want = elem[f.type] * f.length if f.type in elem else C.STRUCTS[f.type][0]
        assert f.size == want, f.name


def test_every_struct_of_the_field_lists_is_reported():
    """Each ``*_FIELDS`` list of oh_fields.h is a struct the binding reports."""
    text = (CSRC / "oh_fields.h").read_text()
    lists = set(re.findall(r"#define OH_([A-Z_]+)_FIELDS\(", text))
    assert {"oh_" + n.lower() for n in lists} == set(C.STRUCTS)


def test_flat_layout_is_the_nested_one():
    """``LAYOUT["ctrl.X"]`` is ``oh_ctrl.cfg.X`` or ``oh_ctrl.ws.<part>.X`` (state, cache,
    scratch, stats); robot fields too."""
    ctrl = C.STRUCTS["oh_ctrl"][1]
    for part, struct in (("cfg", "oh_ctrl_cfg"), ("ws", "oh_ctrl_ws")):
        for f in C.STRUCTS[struct][1].values():
            assert C.LAYOUT[f"ctrl.{f.name}"] == ctrl[part].offset + f.offset
    ws = ctrl["ws"].offset
    for part in ("state", "cache", "scratch", "stats"):
        base = ws + C.STRUCTS["oh_ctrl_ws"][1][part].offset
        for f in C.STRUCTS[f"oh_ctrl_{part}"][1].values():
            assert C.LAYOUT[f"ctrl.{f.name}"] == base + f.offset, f.name
    for f in C.STRUCTS["oh_robot"][1].values():
        assert C.LAYOUT[f"robot.{f.name}"] == f.offset
    for kind, struct in (("ctrl", "oh_ctrl"), ("filter", "oh_filter"), ("robot", "oh_robot")):
        assert C.LAYOUT[f"{kind}_size"] == C.STRUCTS[struct][0]


@pytest.mark.parametrize(
    "names,struct",
    [
        (C.CTRL_COUNTERS, "oh_ctrl_stats"),
        (C.FILTER_COUNTERS, "oh_filter_ws"),
        (C.LATE_COUNTERS, "oh_late"),
    ],
)
def test_counters_are_one_run_of_their_struct(names, struct):
    """A counter group is a contiguous run of fields, read as one array."""
    fields = C.STRUCTS[struct][1]
    offs = [fields[n].offset for n in names]
    step = fields[names[0]].size
    assert names and offs == list(range(offs[0], offs[0] + step * len(names), step))


def test_views_read_the_fields_with_their_types():
    """The controller's views have the fields' sizes; ``factored`` is read as an int."""
    cb = C.CtrlBuffer()
    ws = {**C.STRUCTS["oh_ctrl_state"][1], **C.STRUCTS["oh_ctrl_cache"][1]}
    assert cb.factored.dtype.itemsize == ws["factored"].size and ws["factored"].type == "int"
    for name in ("P", "K", "u", "u_last", "A", "B", "S"):
        assert getattr(cb, name).nbytes == ws[name].size, name
    cb.P[:] = np.arange(36.0).reshape(6, 6)
    raw = cb.buf.view(np.uint8)[C.LAYOUT["ctrl.P"] : C.LAYOUT["ctrl.P"] + ws["P"].size]
    np.testing.assert_array_equal(raw.view(np.float64), np.arange(36.0))


def test_model_fields_follow_robot_params():
    """The model block's physical entries are RobotParams' first fields, in order."""
    physical = C.MODEL_FIELDS[: C.N_PHYSICAL]
    params = tuple(f.name for f in dataclasses.fields(RobotParams))
    assert physical == params[: C.N_PHYSICAL]
    assert params[C.N_PHYSICAL] not in C.MODEL_FIELDS
    assert C.MODEL_FIELDS[C.N_PHYSICAL :] == ("iM", "iJ", "k", "kw", "eps", "paper", "smooth")


def test_counters_are_integers_read_as_integers():
    """Counters are C ints, and every counter view reads them as such."""
    for names, struct in (
        (C.CTRL_COUNTERS, "oh_ctrl_stats"),
        (C.FILTER_COUNTERS, "oh_filter_ws"),
        (C.LATE_COUNTERS, "oh_late"),
    ):
        assert {C.STRUCTS[struct][1][n].type for n in names} == {"int"}, struct
    cb, fb = C.CtrlBuffer(), C.FilterBuffer()
    for v, names in ((cb.counters, C.CTRL_COUNTERS), (fb.counters, C.FILTER_COUNTERS)):
        assert v.dtype == np.intc and v.shape == (len(names),)
    rows = C.new("robot", 3)
    v = C.counters(rows, "ctrl", C.LAYOUT["robot.ctrl"])
    v[1, C.CTRL_COUNTERS.index("fallbacks")] = 7
    o = C.LAYOUT["robot.ctrl"] + C.LAYOUT["ctrl.fallbacks"]
    assert rows[1].view(np.uint8)[o : o + C.INT_SIZE].view(np.intc)[0] == 7
    assert C.CtrlBuffer().counter("steps") == 0
