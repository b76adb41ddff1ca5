"""The FMUs' log messages, each to its own runtime, and instantiation that asks again with
logging on when an FMU refuses (so that it says why)."""

from __future__ import annotations


# fmpy's logger proxy formats an FMU's variadic log messages in C, but it keeps one Python
# target per process. Every FmuRuntime therefore registers the same target, _dispatch, and
# tells its instances apart by the component environment it passes to the FMU (its own
# number), so each FMU's messages reach its own log however many are open. Inside another
# tool's process (the system FMU) registering it would take the host's messages, so the
# system FMU turns it off; our own FMUs' messages need no formatting.
LOGGER_PROXY = True
LOGS: dict[int, list] = {}  # environment number -> the log of that FmuRuntime
_DISPATCH = None


def dispatcher():
    """The one ctypes logger of the process (kept alive here), dispatching by environment."""
    global _DISPATCH
    if _DISPATCH is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        def dispatch(environment, name, status, category, message):
            log = LOGS.get(environment or 0)
            if log is not None:
                log.append(message.decode("utf-8", "replace"))

        _DISPATCH = fmi2CallbackLoggerTYPE(dispatch)
    return _DISPATCH


def instantiate2(fmu, callbacks) -> None:
    """``fmi2Instantiate`` with logging off (an FMU may log every call with it on); when the
    FMU refuses, once more with logging on, so that it says why (a PythonFMU's import
    error, a license check) and its messages reach the error."""
    try:
        fmu.instantiate(callbacks=callbacks)
    except Exception:
        fmu.instantiate(callbacks=callbacks, loggingOn=True)
