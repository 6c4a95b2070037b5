"""The RTDE wire format (protocol version 2): packets, recipe names and their types.

A packet is ``>H size`` (header included), ``B type`` and a payload.  The output names a
controller knows, with their RTDE types, are those of UR's RTDE guide; a few appear only
from a controller version on (``AVAILABLE_FROM``), and a name the reported version does
not have is answered ``NOT_FOUND``, as the real controller does.
"""
from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from functools import cached_property

REQUEST_PROTOCOL_VERSION = 86   # 'V'
GET_URCONTROL_VERSION = 118     # 'v'
TEXT_MESSAGE = 77               # 'M'
DATA_PACKAGE = 85               # 'U'
SETUP_OUTPUTS = 79              # 'O'
SETUP_INPUTS = 73               # 'I'
START = 83                      # 'S'
PAUSE = 80                      # 'P'

HEADER = struct.Struct(">HB")

# RTDE type name -> struct format (big endian, no header)
TYPE_FORMATS = {"DOUBLE": "d", "UINT32": "I", "UINT64": "Q", "INT32": "i", "BOOL": "?", "UINT8": "B",
                "VECTOR6D": "6d", "VECTOR3D": "3d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I"}

_V6 = "VECTOR6D"
OUTPUTS: dict[str, str] = {
    "timestamp": "DOUBLE", "target_q": _V6, "target_qd": _V6, "target_qdd": _V6, "target_current": _V6,
    "target_moment": _V6, "actual_q": _V6, "actual_qd": _V6, "actual_qdd": _V6, "actual_current": _V6,
    "actual_current_as_torque": _V6, "actual_moment": _V6, "joint_control_output": _V6, "actual_TCP_pose": _V6,
    "actual_TCP_speed": _V6, "actual_TCP_force": _V6, "target_TCP_pose": _V6, "target_TCP_speed": _V6,
    "actual_digital_input_bits": "UINT64", "joint_temperatures": _V6, "actual_execution_time": "DOUBLE",
    "robot_mode": "INT32", "joint_mode": "VECTOR6INT32", "safety_mode": "INT32", "safety_status": "INT32",
    "actual_tool_accelerometer": "VECTOR3D", "speed_scaling": "DOUBLE", "target_speed_fraction": "DOUBLE",
    "actual_momentum": "DOUBLE", "actual_main_voltage": "DOUBLE", "actual_robot_voltage": "DOUBLE",
    "actual_robot_current": "DOUBLE", "actual_joint_voltage": _V6, "actual_digital_output_bits": "UINT64",
    "runtime_state": "UINT32", "robot_status_bits": "UINT32", "safety_status_bits": "UINT32",
    "standard_analog_input0": "DOUBLE", "standard_analog_input1": "DOUBLE", "standard_analog_output0": "DOUBLE",
    "standard_analog_output1": "DOUBLE", "ft_raw_wrench": _V6, "payload": "DOUBLE", "payload_cog": "VECTOR3D",
    "payload_inertia": _V6, "elbow_position": "VECTOR3D", "elbow_velocity": "VECTOR3D",
    "output_bit_registers0_to_31": "UINT32", "output_bit_registers32_to_63": "UINT32",
    "tool_mode": "UINT32", "tool_output_voltage": "INT32", "tool_output_current": "DOUBLE",
    "tool_temperature": "DOUBLE", "tcp_force_scalar": "DOUBLE", "actual_tool_force": _V6,
}
OUTPUTS.update({f"output_int_register_{i}": "INT32" for i in range(48)})
OUTPUTS.update({f"output_double_register_{i}": "DOUBLE" for i in range(48)})

INPUTS: dict[str, str] = {
    "speed_slider_mask": "UINT32", "speed_slider_fraction": "DOUBLE",
    "standard_digital_output_mask": "UINT8", "standard_digital_output": "UINT8",
    "configurable_digital_output_mask": "UINT8", "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8", "tool_digital_output": "UINT8",
    "standard_analog_output_mask": "UINT8", "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE", "standard_analog_output_1": "DOUBLE",
    "input_bit_registers0_to_31": "UINT32", "input_bit_registers32_to_63": "UINT32",
    "external_force_torque": _V6,
}
INPUTS.update({f"input_int_register_{i}": "INT32" for i in range(48)})
INPUTS.update({f"input_double_register_{i}": "DOUBLE" for i in range(48)})
INPUTS.update({f"input_bit_register_{i}": "BOOL" for i in range(64, 128)})

# name -> first controller version (major, minor, bugfix) that has it (e-Series, 5.x)
AVAILABLE_FROM: dict[str, tuple[int, int, int]] = {
    "actual_current_as_torque": (5, 23, 0), "ft_raw_wrench": (5, 9, 0), "payload": (5, 5, 1),
    "payload_cog": (5, 5, 1), "payload_inertia": (5, 11, 0), "safety_status": (5, 3, 0),
    "external_force_torque": (5, 0, 0),
}
_UPPER = re.compile(r"^(input|output)_(int|double)_register_(\d+)$")


def parse_version(text: str) -> tuple[int, int, int, int]:
    parts = [int(x) for x in text.split(".")]
    if not 2 <= len(parts) <= 4 or any(x < 0 for x in parts):
        raise ValueError(f"controller version {text!r}: expected MAJOR.MINOR[.BUGFIX[.BUILD]], e.g. 5.15.0")
    return tuple(parts + [0] * (4 - len(parts)))  # type: ignore[return-value]


def known(name: str, table: dict[str, str], version: tuple[int, ...]) -> str | None:
    """The RTDE type of ``name`` at this controller version, or None (``NOT_FOUND``)."""
    t = table.get(name)
    if t is None:
        return None
    since = AVAILABLE_FROM.get(name)
    if since is not None and tuple(version[:3]) < since:
        return None
    m = _UPPER.match(name)
    if m and int(m.group(3)) >= 24 and tuple(version[:2]) < (5, 3):
        return None   # the upper register range came with 5.3 (3.9 on CB3)
    return t


@dataclass(frozen=True)
class Recipe:
    """One setup: its id, the names and their struct (``None`` when any name is unknown)."""

    rid: int
    names: tuple[str, ...]
    types: tuple[str | None, ...]

    @cached_property
    def valid(self) -> bool:
        return all(t is not None for t in self.types)

    @cached_property
    def struct(self) -> struct.Struct:
        return struct.Struct(">" + "".join(TYPE_FORMATS[t] for t in self.types))  # type: ignore[index]

    @cached_property
    def fields(self) -> tuple[tuple[str, int], ...]:
        """``(name, vector length or 0 for a scalar)`` per name, for :meth:`pack`."""
        return tuple((n, int(TYPE_FORMATS[t][:-1]) if TYPE_FORMATS[t][0].isdigit() else 0)  # type: ignore[index]
                     for n, t in zip(self.names, self.types))

    def pack(self, values: dict) -> bytes:
        """A data package's payload (recipe id + values) from ``values`` by name; a missing
        name is zeros, a vector is cut or padded to its length."""
        vals: list = []
        for name, n in self.fields:
            x = values.get(name)
            if not n:
                vals.append(0 if x is None else x)
            elif x is None:
                vals.extend([0] * n)
            else:
                vals.extend(x if len(x) == n else list(x)[:n] + [0] * (n - len(x)))
        return bytes([self.rid]) + self.struct.pack(*vals)

    def reply_types(self, in_use: set[str] = frozenset()) -> str:
        return ",".join("IN_USE" if n in in_use else (t or "NOT_FOUND") for n, t in zip(self.names, self.types))


def packet(kind: int, payload: bytes = b"") -> bytes:
    return HEADER.pack(HEADER.size + len(payload), kind) + payload


def split_names(payload: bytes) -> tuple[str, ...]:
    return tuple(n.strip() for n in payload.decode("ascii", errors="replace").split(",") if n.strip())


def unpack_inputs(recipe: Recipe, body: bytes) -> dict[str, object]:
    """An input data package's values by name; a short package fills what it carries."""
    out: dict[str, object] = {}
    off = 0
    for name, t in zip(recipe.names, recipe.types):
        f = struct.Struct(">" + TYPE_FORMATS[t])  # type: ignore[index]
        if off + f.size > len(body):
            break
        vals = f.unpack_from(body, off)
        off += f.size
        out[name] = vals if len(vals) > 1 else vals[0]
    return out
