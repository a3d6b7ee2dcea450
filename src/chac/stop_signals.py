"""Stopping a run cleanly on SIGINT/SIGTERM: the first signal asks for a checkpoint at the next
episode boundary, a second SIGINT aborts at once."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any


@contextlib.contextmanager
def graceful_stop(requested: Callable[[], bool], request: Callable[[], None]) -> Iterator[None]:
    """While inside, the first SIGINT/SIGTERM calls ``request()`` (the trainer then saves a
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
            return  # a repeated SIGTERM (a sweep sends one every second until the run stops)
        request()
        print_in_signal_handler(
            "chac: stopping after this episode to save a checkpoint (Ctrl-C again to abort without it)"
        )

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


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
