"""RTDE wire format for the fake UR controller (the controller side of TCP 30004).

Every message is a big-endian header ``>HB`` (uint16 size including the 3 header bytes, uint8
type) followed by the payload. Variable types follow the RTDE specification; ``ur_rtde`` ignores
the type names the controller returns and unpacks with its own table, which matches this one.
"""

from __future__ import annotations

import re
import socket
import struct

HEADER = struct.Struct(">HB")

MSG_PROTOCOL_VERSION = ord("V")
MSG_CONTROLLER_VERSION = ord("v")
MSG_TEXT = ord("M")
MSG_DATA = ord("U")
MSG_SETUP_OUTPUTS = ord("O")
MSG_SETUP_INPUTS = ord("I")
MSG_START = ord("S")
MSG_PAUSE = ord("P")

#: RTDE type name -> struct format (big-endian, no header).
TYPE_FORMATS = {
    "BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
    "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I",
}

_V6 = "VECTOR6D"
#: Output variable name -> RTDE type (the variables ur_rtde 1.6.5 subscribes, plus a few more).
OUTPUT_TYPES = {
    "timestamp": "DOUBLE", "target_q": _V6, "target_qd": _V6, "target_qdd": _V6,
    "target_current": _V6, "target_moment": _V6, "actual_q": _V6, "actual_qd": _V6,
    "actual_current": _V6, "joint_control_output": _V6, "actual_TCP_pose": _V6,
    "actual_TCP_speed": _V6, "actual_TCP_force": _V6, "target_TCP_pose": _V6,
    "target_TCP_speed": _V6, "actual_digital_input_bits": "UINT64",
    "joint_temperatures": _V6, "actual_execution_time": "DOUBLE", "robot_mode": "INT32",
    "joint_mode": "VECTOR6INT32", "safety_mode": "INT32", "safety_status": "INT32",
    "actual_tool_accelerometer": "VECTOR3D", "speed_scaling": "DOUBLE",
    "target_speed_fraction": "DOUBLE", "actual_momentum": "DOUBLE",
    "actual_main_voltage": "DOUBLE", "actual_robot_voltage": "DOUBLE",
    "actual_robot_current": "DOUBLE", "actual_joint_voltage": _V6,
    "actual_digital_output_bits": "UINT64", "runtime_state": "UINT32",
    "standard_analog_input0": "DOUBLE", "standard_analog_input1": "DOUBLE",
    "standard_analog_output0": "DOUBLE", "standard_analog_output1": "DOUBLE",
    "robot_status_bits": "UINT32", "safety_status_bits": "UINT32", "ft_raw_wrench": _V6,
    "payload": "DOUBLE", "payload_cog": "VECTOR3D", "payload_inertia": _V6,
    "output_bit_registers0_to_31": "UINT32", "output_bit_registers32_to_63": "UINT32",
    "tool_output_voltage": "INT32", "tool_output_current": "DOUBLE",
    "tool_temperature": "DOUBLE", "elbow_position": "VECTOR3D", "elbow_velocity": "VECTOR3D",
}
#: Input variable name -> RTDE type (registers are matched by pattern below).
INPUT_TYPES = {
    "external_force_torque": _V6, "speed_slider_mask": "UINT32",
    "speed_slider_fraction": "DOUBLE", "standard_digital_output_mask": "UINT8",
    "standard_digital_output": "UINT8", "configurable_digital_output_mask": "UINT8",
    "configurable_digital_output": "UINT8", "tool_digital_output_mask": "UINT8",
    "tool_digital_output": "UINT8", "standard_analog_output_mask": "UINT8",
    "standard_analog_output_type": "UINT8", "standard_analog_output_0": "DOUBLE",
    "standard_analog_output_1": "DOUBLE", "input_bit_registers0_to_31": "UINT32",
    "input_bit_registers32_to_63": "UINT32",
}
_REGISTER = re.compile(r"^(input|output)_(int|double|bit)_register_(\d+)$")


def variable_type(name: str, direction: str) -> str | None:
    """RTDE type of variable ``name`` for ``direction`` ("input"/"output"), None if unknown."""
    match = _REGISTER.match(name)
    if match:
        if match.group(1) != direction or int(match.group(3)) > 47:
            return None
        return {"int": "INT32", "double": "DOUBLE", "bit": "BOOL"}[match.group(2)]
    table = OUTPUT_TYPES if direction == "output" else INPUT_TYPES
    return table.get(name)


def recipe_struct(types: list[str]) -> struct.Struct:
    """The big-endian struct that packs values of ``types`` in order."""
    return struct.Struct(">" + "".join(TYPE_FORMATS[t] for t in types))


def flatten(values: list, types: list[str]) -> list:
    """Flatten vector values so they can be packed with :func:`recipe_struct`."""
    out: list = []
    for value, type_name in zip(values, types, strict=True):
        if type_name.startswith("VECTOR"):
            out.extend(value)
        else:
            out.append(value)
    return out


def unflatten(flat: tuple, types: list[str]) -> list:
    """Regroup values unpacked with :func:`recipe_struct` into one value per variable."""
    out: list = []
    i = 0
    for type_name in types:
        n = {"VECTOR3D": 3, "VECTOR6D": 6, "VECTOR6INT32": 6, "VECTOR6UINT32": 6}.get(type_name, 1)
        out.append(list(flat[i:i + n]) if n > 1 else flat[i])
        i += n
    return out


def message(msg_type: int, payload: bytes = b"") -> bytes:
    """One framed RTDE message."""
    return HEADER.pack(HEADER.size + len(payload), msg_type) + payload


def recv_exact(sock: socket.socket, n: int) -> bytes:
    """Read exactly ``n`` bytes; raises ConnectionError when the peer closes first."""
    chunks = []
    while n > 0:
        chunk = sock.recv(n)
        if not chunk:
            raise ConnectionError("peer closed the connection")
        chunks.append(chunk)
        n -= len(chunk)
    return b"".join(chunks)


def read_message(sock: socket.socket) -> tuple[int, bytes]:
    """Read one framed message: (type, payload)."""
    size, msg_type = HEADER.unpack(recv_exact(sock, HEADER.size))
    return msg_type, recv_exact(sock, size - HEADER.size) if size > HEADER.size else b""
