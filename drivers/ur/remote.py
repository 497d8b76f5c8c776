"""ur_rtde in a child process: :class:`URHost` starts and kills it, :class:`Remote` proxies one
ur_rtde client in it.

Why a process and not a thread (measured with the fake controller streaming no data): ur_rtde's
``RTDEControlInterface`` constructor holds the GIL while it loops on reconnect; built in a worker
thread it froze the whole interpreter (``Thread.join(3.0)`` had not returned after 40 s, a
ticker thread ran once, Ctrl-C did nothing). In a child process the constructor freezes only
the child: armcal waits on a socket with a deadline (interruptible by Ctrl-C) and kills the
child with SIGKILL, which ends every ur_rtde connection and thread at once. The child is in its
own session, so the terminal's Ctrl-C reaches only armcal, which may still need the child to
stop the arm.

Every request is bounded: a proxy call waits at most its timeout, then the host is declared hung
(:class:`HostHung`), killed, and its link's owner told (``on_hang``). Exceptions raised in the
child come back as the built-in type of the same name (RuntimeError, ValueError, OSError) with
the message, so :func:`armcal.drivers.ur.link.translate` words them as before. Times: seconds.
"""

from __future__ import annotations

import builtins
import contextlib
import os
import pickle
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

from armcal.core.errors import LinkLostError

HOST_SCRIPT = Path(__file__).with_name("host.py")
_LENGTH = struct.Struct(">I")
_KNOWN = (RuntimeError, ValueError, OSError, TypeError, KeyError, AttributeError, ImportError,
          ModuleNotFoundError)


#: Signals that interrupt armcal (Ctrl-C; SIGTERM and SIGHUP when the CLI maps them to it).
INTERRUPT_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def sigint_deferred():
    """Hold a Ctrl-C (SIGINT), or a SIGTERM / SIGHUP that armcal handles, arriving inside the
    block until the block is done, then deliver it as usual: a request frame is never torn, a
    reply chunk never dropped. Only the main thread installs signal handlers; elsewhere this
    does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list = []
    previous = {}
    for sig in INTERRUPT_SIGNALS:
        handler = signal.getsignal(sig)
        if sig == signal.SIGINT or callable(handler):
            previous[sig] = signal.signal(sig, lambda signum, frame: held.append((signum, frame)))
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if held:
        signum, frame = held[0]
        handler = previous[signum]
        if callable(handler):
            handler(signum, frame)  # default_int_handler: KeyboardInterrupt
        elif handler == signal.SIG_DFL:
            os.kill(os.getpid(), signum)


class HostHung(LinkLostError):
    """The host process did not answer in time (it was killed) or is gone: the link is lost."""


class AsyncStatus:
    """``AsyncOperationStatus`` as returned through the host (same method names)."""

    def __init__(self, data: dict):
        self._data = data

    def isAsyncOperationRunning(self) -> bool:  # noqa: N802 - ur_rtde's name
        return self._data["running"]

    def operationId(self) -> int:  # noqa: N802 - ur_rtde's name
        return self._data["id"]

    def progress(self) -> int:
        return self._data["progress"]


class URHost:
    """One child process holding ur_rtde clients. Not thread-safe beyond one caller at a time
    plus :meth:`kill` from anywhere.

    Attributes:
        on_hang: called once with the reason when the host hangs or dies (before HostHung).
        dead: why the host is unusable (None while it runs).
    """

    def __init__(self, start_timeout: float = 10.0,
                 on_hang: Callable[[str], None] | None = None):
        self.on_hang = on_hang
        self.dead: str | None = None
        self._lock = threading.RLock()
        self._rid = 0
        self._buffer = b""
        self._log = tempfile.TemporaryFile()
        parent, child = socket.socketpair()
        try:
            self._proc = subprocess.Popen(
                [sys.executable, str(HOST_SCRIPT), str(child.fileno()), str(os.getpid())],
                pass_fds=(child.fileno(),), stdin=subprocess.DEVNULL, stdout=self._log,
                stderr=subprocess.STDOUT, start_new_session=True, close_fds=True)
        finally:
            child.close()
        self._sock = parent
        try:
            if self._receive(0, time.monotonic() + start_timeout) != "ready":
                raise HostHung("the ur_rtde host process did not start")
        except BaseException:
            self.kill("did not start")
            raise

    # -- requests ----------------------------------------------------------------------------
    def request(self, op: str, target: str, name: str, args: tuple = (), *,
                timeout: float, threaded: bool = False):
        """Run one request in the host, waiting at most ``timeout`` s for the answer."""
        with self._lock:
            if self.dead is not None:
                self._fail(f"the ur_rtde host process is gone ({self.dead})")
            self._rid += 1
            rid = self._rid
            data = pickle.dumps((rid, op, target, name, tuple(args), threaded))
            try:
                with sigint_deferred():  # a torn frame would make the stream unusable
                    self._sock.sendall(_LENGTH.pack(len(data)) + data)
            except OSError as exc:
                self._fail(f"sending {name} failed: {exc}")
            ok, value = self._receive(rid, time.monotonic() + timeout, what=f"{target}.{name}",
                                      timeout=timeout)
        if ok:
            return AsyncStatus(value) if isinstance(value, dict) and "async_status" in value \
                else value
        kind, message = value
        cls = getattr(builtins, kind, None)
        raise (cls if isinstance(cls, type) and issubclass(cls, _KNOWN) else RuntimeError)(
            message)

    def _receive(self, rid: int, deadline: float, what: str = "start",
                 timeout: float = 0.0):
        while True:
            while len(self._buffer) >= _LENGTH.size:
                size = _LENGTH.unpack(self._buffer[:_LENGTH.size])[0]
                if len(self._buffer) < _LENGTH.size + size:
                    break
                frame = self._buffer[_LENGTH.size:_LENGTH.size + size]
                self._buffer = self._buffer[_LENGTH.size + size:]
                got, ok, value = pickle.loads(frame)
                if got == rid:
                    return value if rid == 0 else (ok, value)
                # an answer to a request abandoned earlier (Ctrl-C): dropped
            left = deadline - time.monotonic()
            if left <= 0:
                self._fail(f"{what} did not return within {timeout:.1f} s{self._said()}")
            ready, _, _ = select.select([self._sock], [], [], left)
            if ready:
                with sigint_deferred():  # a chunk read must reach the buffer
                    try:
                        chunk = self._sock.recv(1 << 20)
                    except OSError as exc:
                        chunk, why = b"", str(exc)
                    else:
                        why = "exited"
                        self._buffer += chunk
                if not chunk:
                    code = self._proc.poll()
                    self._fail(f"the ur_rtde host process {why} (exit code {code}) during "
                               f"{what}{self._said()}")

    def _fail(self, reason: str):
        self.kill(reason)
        if self.on_hang is not None:
            self.on_hang(reason)  # the link's owner marks itself lost (idempotent)
        raise HostHung(reason)

    def _said(self) -> str:
        line = self.output_tail()
        return f"; ur_rtde said: {line!r}" if line else ""

    def output_tail(self) -> str:
        """The last line ur_rtde printed in the host (its stdout and stderr), or ''."""
        try:
            size = os.fstat(self._log.fileno()).st_size
            data = os.pread(self._log.fileno(), 2000, max(0, size - 2000))
        except (OSError, ValueError):
            return ""
        lines = [ln.strip() for ln in data.decode(errors="replace").splitlines() if ln.strip()]
        return lines[-1] if lines else ""

    # -- ending ------------------------------------------------------------------------------
    def kill(self, reason: str = "killed") -> None:
        """SIGKILL the host (every ur_rtde socket and thread ends with it). Safe to repeat."""
        if self.dead is None:
            self.dead = reason
        try:
            self._proc.kill()
        except OSError:
            pass
        try:
            self._proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:  # pragma: no cover - a zombie we cannot reap
            pass
        try:
            self._sock.close()
        except OSError:
            pass

    def exit(self, timeout: float) -> None:
        """Ask the host to exit (its clients already dropped), killing it after ``timeout``."""
        if self.dead is None:
            try:
                self.request("exit", "", "", timeout=timeout)
                self._proc.wait(timeout=timeout)
            except (HostHung, subprocess.TimeoutExpired, OSError):
                pass
        self.kill("exited")
        self._log.close()


class Remote:
    """A ur_rtde client living in a :class:`URHost`: ``remote.getActualQ()`` is one request.

    Plain calls are for ur_rtde's getters of cached state (they run in the host's loop, bounded
    by ``timeout``); :meth:`run` is for calls that wait on the controller (own thread there).
    """

    def __init__(self, host: URHost, name: str, timeout: float):
        self._host, self._name, self._timeout = host, name, timeout

    def run(self, method: str, args: tuple, timeout: float):
        """Call ``method(*args)`` in its own host thread, waiting at most ``timeout`` s."""
        return self._host.request("call", self._name, method, args, timeout=timeout,
                                  threaded=True)

    def __getattr__(self, method: str):
        if method.startswith("_"):
            raise AttributeError(method)

        def call(*args):
            return self._host.request("call", self._name, method, args, timeout=self._timeout)

        call.remote = (self, method)
        return call
