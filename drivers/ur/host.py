"""The ur_rtde host process: owns the ur_rtde clients of one link and serves calls to them.

Run by :class:`armcal.drivers.ur.remote.URHost` as ``python host.py FD`` (FD: its end of a
socket pair). ur_rtde's constructors hold the GIL and can loop for ever on a controller that
answers its handshake but streams no data (measured: ``RTDEControlInterface`` never returned in
40 s, and a watchdog thread in the same process could not run at all), so they run here, where
the armcal process can always kill them. This file imports nothing of armcal.

Wire: frames of ``>I`` length + pickle. Request ``(rid, op, target, name, args, threaded)``;
``op`` is ``new`` (construct ``name`` = ``module.Class`` as ``target``), ``call`` (call
``target.name(*args)``), ``const`` (read ``module.Class.name``), ``drop`` (forget ``target``,
disconnecting it) or ``exit``. ``threaded`` calls run in their own thread, so that a call
waiting on the controller does not hold up the others. Reply ``(rid, True, value)`` or
``(rid, False, (exception type name, message))``. The process ignores SIGINT, SIGTERM and SIGHUP
(the terminal's Ctrl-C, a kill of the process group or a closed terminal belong to armcal, which
may still need this process to stop the arm) and dies with its parent (``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import ctypes
import importlib
import os
import pickle
import signal
import socket
import struct
import sys
import threading

_LENGTH = struct.Struct(">I")


def _die_with_parent(parent: int) -> None:
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:
        os._exit(0)


def _plain(value):
    """A picklable copy of a ur_rtde return value."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "__int__") and hasattr(value, "name"):  # a pybind11 enum (flags)
        return int(value)
    if hasattr(value, "operationId"):  # AsyncOperationStatus
        return {"async_status": True, "running": bool(value.isAsyncOperationRunning()),
                "id": int(value.operationId()), "progress": int(value.progress())}
    return list(value)


class Host:
    def __init__(self, sock: socket.socket):
        self.sock = sock
        self.objects: dict[str, object] = {}
        self.send_lock = threading.Lock()

    def reply(self, message) -> None:
        data = pickle.dumps(message)
        with self.send_lock:
            self.sock.sendall(_LENGTH.pack(len(data)) + data)

    def serve(self) -> None:
        reader = self.sock.makefile("rb")
        self.reply((0, True, "ready"))
        while True:
            head = reader.read(_LENGTH.size)
            if len(head) < _LENGTH.size:
                return  # the armcal process closed its end (or died)
            request = pickle.loads(reader.read(_LENGTH.unpack(head)[0]))
            rid, op, target, name, args, threaded = request
            if op == "exit":
                self.reply((rid, True, None))
                return
            if threaded:
                threading.Thread(target=self.run, args=(request,), daemon=True).start()
            else:
                self.run(request)

    def run(self, request) -> None:
        rid, op, target, name, args, _ = request
        try:
            value = _plain(self.execute(op, target, name, args))
            message = (rid, True, value)
        except Exception as exc:  # handed back to armcal, which translates it
            message = (rid, False, (type(exc).__name__, " ".join(str(exc).split())))
        try:
            self.reply(message)
        except OSError:
            os._exit(0)

    def execute(self, op: str, target: str, name: str, args):
        if op == "new":
            module, cls = name.rsplit(".", 1)
            self.objects[target] = getattr(importlib.import_module(module), cls)(*args)
            return None
        if op == "const":
            module, cls = target.rsplit(".", 1)
            return getattr(getattr(importlib.import_module(module), cls), name)
        if op == "drop":
            client = self.objects.pop(target, None)
            if client is not None and hasattr(client, "disconnect"):
                client.disconnect()
            return None
        return getattr(self.objects[target], name)(*args)


def main(argv: list[str]) -> int:
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.SIG_IGN)
    _die_with_parent(int(argv[2]) if len(argv) > 2 else os.getppid())
    sock = socket.socket(fileno=int(argv[1]))
    Host(sock).serve()
    sys.stdout.flush()
    os._exit(0)  # no destructors: ur_rtde's may block on threads of a dead link


if __name__ == "__main__":
    sys.exit(main(sys.argv))
