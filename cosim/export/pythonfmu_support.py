"""What every Python-driven FMU of this project needs around pythonfmu 0.7.0.

pythonfmu re-executes an FMU's script at every instantiation (``findClass`` in its
PySlaveInstance.cpp): it keeps what each execution defines (it never releases the
classes' MRO list) and then releases the module's namespace, a reference it borrowed and
never took. An FMU script of ours therefore stays a few lines: it calls
:func:`keep_alive` (one reference per execution, which balances the release; without it
the namespace is freed after a few instantiations and the host crashes) and takes its
slave class from :func:`cached_class` (made once, handed out again: no class per
instantiation).
"""

from __future__ import annotations

_NAMESPACES: list = []
_CLASSES: dict = {}


def keep_alive(namespace: dict) -> None:
    """Hold one more reference to an FMU script's namespace (8 bytes per instantiation)."""
    _NAMESPACES.append(namespace)


def entry(values: dict, key: str) -> dict:
    """The ``getter`` and ``setter`` of a pythonfmu variable kept in ``values[key]``."""
    def set_value(value) -> None:
        values[key] = float(value)

    return {"getter": lambda: values[key], "setter": set_value}


def element(array, index: int):
    """The getter of a pythonfmu output kept in ``array[index]``."""
    return lambda: float(array[index])


def cached_class(name: str, base: type, settings: dict) -> type:
    """The subclass ``name`` of ``base`` with ``SETTINGS = settings``, made on the first call."""
    key = (name, base.__qualname__, repr(sorted(settings.items())))
    if key not in _CLASSES:
        _CLASSES[key] = type(name, (base,), {"SETTINGS": settings, "__module__": base.__module__})
    return _CLASSES[key]
