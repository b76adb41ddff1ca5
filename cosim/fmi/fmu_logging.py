"""The FMUs' log messages, each to its own runtime, and instantiation that asks again with
logging on when an FMU refuses (so that it says why)."""

from __future__ import annotations

from ctypes import byref
from typing import Callable


# fmpy's logger proxy formats an FMU's variadic log messages in C, but it keeps one Python
# target per process: the logger of the callbacks registered last. A ctypes logger that is
# freed while it is that target (its owner collected) crashes the process at the next message
# of any FMU with proxied callbacks, fmpy's default ones included. Every FMI 2.0 instance made
# here (and the tests' helpers) therefore registers the same target, the dispatcher kept alive
# below, and is told apart by the component environment it passes to the FMU (a number of its
# own), so each FMU's messages reach its own sink however many are open. Inside another tool's
# process (the system FMU) registering it would take the host's messages, so the system FMU
# turns it off; our own FMUs' messages need no formatting.
LOGGER_PROXY = True
LOGS: dict[int, Callable[[int, str], None]] = {}  # environment number -> sink(status, text) of that FMU
_DISPATCH = None


def dispatcher():
    """The one ctypes logger of the process (kept alive here), dispatching by environment."""
    global _DISPATCH
    if _DISPATCH is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        def dispatch(environment, name, status, category, message):
            sink = LOGS.get(environment or 0)
            if sink is not None:
                sink(status, message.decode("utf-8", "replace"))

        _DISPATCH = fmi2CallbackLoggerTYPE(dispatch)
    return _DISPATCH


def callbacks2(environment: int, sink: Callable[[int, str], None], proxy: bool):
    """FMI 2.0 callback functions whose log messages go to ``sink(status, text)``:
    ``environment`` is a number no other open FMU uses (``id`` of its owner); :func:`forget`
    it when the FMU is freed. ``proxy``: through fmpy's proxy, which formats the message's
    printf arguments (:data:`LOGGER_PROXY`, unless the caller is the process's host). Keep the
    returned structure as long as the FMU lives."""
    from fmpy import calloc, free
    from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions
    from fmpy.logging import addLoggerProxy

    LOGS[environment] = sink
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = dispatcher()
    callbacks.componentEnvironment = environment
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    if proxy:
        addLoggerProxy(byref(callbacks))
    return callbacks


def forget(environment) -> None:
    """The FMU of ``environment`` was freed: its later messages (none are expected) are dropped."""
    LOGS.pop(environment, None)


def instantiate2(fmu, callbacks) -> None:
    """``fmi2Instantiate`` with logging off (an FMU may log every call with it on); when the
    FMU refuses, once more with logging on, so that it says why (a PythonFMU's import
    error, a license check) and its messages reach the error."""
    try:
        fmu.instantiate(callbacks=callbacks)
    except Exception:
        fmu.instantiate(callbacks=callbacks, loggingOn=True)
