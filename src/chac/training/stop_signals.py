"""Stopping a run cleanly on SIGINT, SIGTERM or SIGHUP: the first signal asks for a checkpoint at
the next episode boundary, a second SIGINT aborts at once."""

from __future__ import annotations

import contextlib
import errno
import faulthandler
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any

STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)
"""The signals that stop a run or a sweep cleanly: Ctrl-C, a pre-emption, and (where the platform
has it) a closed terminal or a dropped ssh session."""


def install_stop_handler(handler: Callable[[int, Any], None]) -> dict[int, Any]:
    """Set ``handler`` for :data:`STOP_SIGNALS` and return the handlers it replaced.

    A SIGHUP that is ignored (``nohup chac train``) stays ignored: whoever ran it asked for the
    run to go on after the terminal closes."""
    sighup = getattr(signal, "SIGHUP", None)
    previous = {}
    for sig in STOP_SIGNALS:
        if sig == sighup and signal.getsignal(sig) == signal.SIG_IGN:
            continue
        previous[sig] = signal.signal(sig, handler)
    return previous


def dump_stacks_on_sigusr1(then: Callable[[], None] | None = None) -> None:
    """``kill -USR1 PID`` prints every thread's Python stack to stderr and the process goes on: how
    to see where a run or a sweep that seems stuck is (on POSIX; elsewhere nothing). ``then`` (a
    sweep: ask each worker for its stacks) runs after the dump, in the main thread.

    The dump runs as a Python-level handler, in the main thread and holding the GIL, so no other
    thread's frames change while they are read. faulthandler's own C-level handler reads them from
    inside the signal, without the GIL, and can crash the process (python/cpython#116008): it
    did, in a training with update threads, within a few signals. The price is that a main thread
    stuck inside C code prints nothing until it returns (``py-spy dump --pid PID`` shows it)."""
    sigusr1 = getattr(signal, "SIGUSR1", None)
    stderr = sys.__stderr__  # the process's own, whatever a caller has put in sys.stderr
    if sigusr1 is None or stderr is None:
        return
    faulthandler.unregister(sigusr1)  # a registration made before this one would run first

    def dump_then_go_on(signum: int, frame: Any) -> None:
        with contextlib.suppress(OSError, ValueError):  # a stderr without a file descriptor: no dump
            faulthandler.dump_traceback(file=stderr, all_threads=True)
        if then is not None:
            then()

    try:
        signal.signal(sigusr1, dump_then_go_on)
    except ValueError:
        # Off the main thread no Python handler can be set. The C-level one is the only dump left,
        # and better than SIGUSR1's default, which ends the process.
        with contextlib.suppress(OSError, ValueError):
            faulthandler.register(sigusr1, file=stderr, all_threads=True)


def restore_handlers(previous: dict[int, Any]) -> None:
    """Put back the handlers :func:`install_stop_handler` replaced."""
    for sig, handler in previous.items():
        signal.signal(sig, handler)


@contextlib.contextmanager
def signals_blocked(signals: Iterable[int]) -> Iterator[None]:
    """``signals`` blocked in this thread while inside: processes started here inherit the mask
    (they cannot die of them before they set handlers of their own), and one sent meanwhile stays
    pending for this process's handler, not lost. A no-op off the main thread or without
    ``pthread_sigmask``."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, set(signals))
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


class HangupProofStream:
    """A standard stream that outlives its terminal. After a hangup (a closed terminal, a dropped
    ssh session) every write to it fails with EIO; a progress line would then end the run before
    the SIGHUP's checkpoint. Instead the first such write points the descriptor at /dev/null and
    the text is dropped; everything else is the wrapped stream's. Its ``buffer`` (the binary
    stream under a text one, where code writes bytes) is wrapped the same way."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream
        self._buffer: HangupProofStream | None = None

    @property
    def buffer(self) -> HangupProofStream:
        if self._buffer is None:
            self._buffer = HangupProofStream(self._stream.buffer)  # AttributeError for a binary stream
        return self._buffer

    def _hung_up(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)

    def write(self, text: str | bytes) -> int:
        try:
            return self._stream.write(text)
        except OSError as e:
            if e.errno != errno.EIO:
                raise
            self._hung_up()
            return len(text)

    def writelines(self, lines: Iterable[str | bytes]) -> None:
        for line in lines:
            self.write(line)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as e:
            if e.errno != errno.EIO:
                raise
            self._hung_up()
            with contextlib.suppress(OSError):
                self._stream.flush()  # what was buffered goes to /dev/null

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


@contextlib.contextmanager
def outlive_the_terminal() -> Iterator[None]:
    """While inside, ``sys.stdout`` and ``sys.stderr`` that are terminals survive a hangup
    (:class:`HangupProofStream`); streams that are files or pipes are left as they are."""
    saved = sys.stdout, sys.stderr
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        with contextlib.suppress(AttributeError, ValueError, OSError):
            if stream.isatty() and not isinstance(stream, HangupProofStream):
                setattr(sys, name, HangupProofStream(stream))
    try:
        yield
    finally:
        sys.stdout, sys.stderr = saved


@contextlib.contextmanager
def stop_signals_interrupt() -> Iterator[None]:
    """While inside, every one of :data:`STOP_SIGNALS` raises KeyboardInterrupt, as SIGINT does by
    default (a signal that is ignored, SIGHUP under nohup, stays ignored). Off the main thread it
    does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = {sig: signal.getsignal(sig) for sig in STOP_SIGNALS}
    for sig, handler in previous.items():
        if handler is not signal.SIG_IGN:
            signal.signal(sig, interrupt)
    try:
        yield
    finally:
        restore_handlers(previous)


@contextlib.contextmanager
def graceful_stop(requested: Callable[[], bool], request: Callable[[], None]) -> Iterator[None]:
    """While inside, the first of :data:`STOP_SIGNALS` calls ``request()`` (the trainer then saves a
    checkpoint at the next episode boundary); once ``requested()``, a SIGINT raises
    KeyboardInterrupt (the checkpoint of the last epoch stays). Off the main thread (where
    signal handlers cannot be set) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def request_stop(signum: int, frame: Any) -> None:
        if requested():
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            return  # a repeated SIGTERM (a sweep sends one every second until the run stops) or SIGHUP
        request()
        print_in_signal_handler(
            "chac: stopping after this episode to save a checkpoint (Ctrl-C again to abort without it)"
        )

    previous = install_stop_handler(request_stop)
    try:
        yield
    finally:
        restore_handlers(previous)


def print_in_signal_handler(message: str) -> None:
    """Write one line to stderr from a signal handler.

    ``print`` there can interrupt a ``print`` of the main code on the same buffered stream and raise
    "reentrant call inside BufferedWriter"; a raw ``os.write`` of the file descriptor cannot.
    """
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        fd = 2  # a stream without a descriptor (captured output): the process's own stderr
    with contextlib.suppress(OSError):
        os.write(fd, (message + "\n").encode("utf-8", "replace"))
