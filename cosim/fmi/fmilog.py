"""FMU log messages for many instances in one process, on fmpy's logger proxy.

fmpy formats an FMU's printf-style messages in C (`fmpy.logging.addLoggerProxy`) and then calls
ONE process-wide Python callback: the one registered last. A callback per instance would dangle
when that instance's Python objects are collected (a crash at the next message anywhere in the
process) and would receive every instance's messages. So a single callback lives as long as the
process and routes each message by its `componentEnvironment` to the sink registered for it;
messages of FMUs hosted with fmpy's default callbacks are printed the way fmpy prints them.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from ctypes import byref

from fmpy import calloc, free
from fmpy.fmi1 import printLogMessage
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

Sink = Callable[[int, str, str], None]  # (status, category, message)
_SINKS: dict[int, Sink] = {}
_KEYS = itertools.count(1)


def _dispatch(environment, instance_name, status, category, message) -> None:
    sink = _SINKS.get(environment or 0)
    if sink is None:
        printLogMessage(environment, instance_name, status, category, message)
        return
    sink(status, category.decode("utf-8", "replace") if category else "",
         message.decode("utf-8", "replace") if message else "")


_DISPATCH = fmi2CallbackLoggerTYPE(_dispatch)


def routed_callbacks(sink: Sink) -> tuple[fmi2CallbackFunctions, int]:
    """fmi2 callbacks whose logger delivers to `sink`; keep the structure alive while the instance
    lives and `release(key)` after freeing it."""
    key = next(_KEYS)
    _SINKS[key] = sink
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _DISPATCH
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    callbacks.componentEnvironment = key
    try:
        from fmpy.logging import addLoggerProxy
    except Exception:  # pragma: no cover - a platform without fmpy's logging helper: raw messages
        return callbacks, key
    addLoggerProxy(byref(callbacks))
    return callbacks, key


def release(key: int) -> None:
    _SINKS.pop(key, None)
