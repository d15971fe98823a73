"""Named model builders: what a description file's ``builder`` may name.

A description file is data: its ``builder`` is a name looked up here, never a module or
function to import. The names are those cpg-mj ships (:data:`BUILTIN`) and those Python
code registers with :func:`register_builder`; any other name is refused before anything
is imported or called.
"""

from __future__ import annotations

import re
from typing import Callable

from cpg_mj.robots.dmc import dmc_quadruped_spec
from cpg_mj.util.errors import ModelError, ParameterError

BUILTIN: dict[str, Callable] = {"dmc-quadruped": dmc_quadruped_spec}
"""The builders cpg-mj ships, by name."""

_REGISTERED: dict[str, Callable] = {}
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


def register_builder(name: str, fn: Callable) -> None:
    """Let description files name ``fn`` as ``builder = "<name>"``.

    ``fn`` is called with the model file's path and returns an uncompiled
    :class:`mujoco.MjSpec`. A shipped builder's name cannot be taken; registering a name
    again replaces the function.

    Raises:
        ParameterError: a name that is not letters, digits, ``-``, ``_``, ``.``, the
            name of a shipped builder, or ``fn`` not callable.
    """
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise ParameterError(f"builder name must be letters, digits, '-', '_' or '.', got {name!r:.80}")
    if name in BUILTIN:
        raise ParameterError(f"builder name {name!r} is one cpg-mj ships; choose another")
    if not callable(fn):
        raise ParameterError(f"builder {name!r}: expected a function, got {type(fn).__name__}")
    _REGISTERED[name] = fn


def builder_names() -> list[str]:
    return sorted(BUILTIN) + sorted(_REGISTERED)


def find_builder(name: str, where: str) -> Callable:
    """The builder registered as ``name``; nothing is imported. One-line ModelError else."""
    fn = BUILTIN.get(name) or _REGISTERED.get(name)
    if fn is None:
        hint = " (a description names a builder, it cannot import one)" if ":" in name else ""
        raise ModelError(f"{where}: unknown builder {name!r:.80}{hint}; known builders: "
                         f"{', '.join(builder_names())} (Python code adds one with cpg_mj.register_builder)")
    return fn
