"""One way to check a number, for every place a value enters.

Every dataclass of the configuration (:class:`~cpg_mj.network.params.CPGParams`,
:class:`~cpg_mj.sim.config.SimConfig`, :class:`~cpg_mj.robots.legs.LegMapping`,
:class:`~cpg_mj.selection.scoring.Weights`, :class:`~cpg_mj.selection.config.EvalConfig`) validates its
fields with :func:`number` in ``__post_init__``, so a value set from Python, a CLI flag,
``--set``, a configuration file or a sweep grid meets the same bounds and the same
message: ``<dotted name> must be <bound>, got <value>``. Values are echoed as a short
excerpt (:func:`excerpt`), never a 6 MB list.
"""

from __future__ import annotations

import math

import numpy as np

from cpg_mj.util.errors import ParameterError

EXCERPT_CHARS = 60
"""Longest echo of a bad value in an error message (characters)."""


def excerpt(value, limit: int = EXCERPT_CHARS) -> str:
    """``repr(value)``, cut to ``limit`` characters with ``...`` (cheap for huge lists)."""
    if isinstance(value, (list, tuple)) and len(value) > 8:
        head = ", ".join(excerpt(v, 12) for v in value[:4])
        text = f"[{head}, ... ({len(value)} items)]"
    else:
        try:
            text = repr(value)
        except Exception:  # noqa: BLE001 - a repr that fails is still an input problem
            text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def format_value(v: float) -> str:
    return f"{v:g}"


def number(
    value,
    name: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    integer: bool = False,
):
    """``value`` as a finite float (or int with ``integer``), within the given bounds.

    Args:
        value: the value to check; bools and strings are refused (``"1_0"`` is not 10).
        name: the field's dotted name, used in the message (``cpg.A``, ``seconds``).
        gt, ge, lt, le: strict and inclusive lower and upper bounds.
        integer: require an integral value and return an ``int``.

    Raises:
        ParameterError: ``<name> must be a number / finite / an integer / > lo / <= hi,
            got <value>``.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        kind = "an integer" if integer else "a number"
        raise ParameterError(f"{name} must be {kind}, got {excerpt(value)}")
    if integer:
        if isinstance(value, (float, np.floating)):
            if not math.isfinite(value) or value != int(value):
                raise ParameterError(f"{name} must be an integer, got {excerpt(value)}")
        v = int(value)
    else:
        v = float(value)
        if not math.isfinite(v):
            raise ParameterError(f"{name} must be finite, got {excerpt(value)}")
    if gt is not None and not v > gt:
        raise ParameterError(f"{name} must be > {format_value(gt)}, got {format_value(v)}")
    if ge is not None and not v >= ge:
        raise ParameterError(f"{name} must be >= {format_value(ge)}, got {format_value(v)}")
    if lt is not None and not v < lt:
        raise ParameterError(f"{name} must be < {format_value(lt)}, got {format_value(v)}")
    if le is not None and not v <= le:
        raise ParameterError(f"{name} must be <= {format_value(le)}, got {format_value(v)}")
    return v


def choice(value, name: str, options) -> str:
    """``value`` if it is one of ``options`` (strings), else a ParameterError listing them."""
    if not isinstance(value, str) or value not in options:
        raise ParameterError(f"{name} must be one of {', '.join(options)}, got {excerpt(value)}")
    return value


def check_table(d, where: str, keys, error=ParameterError) -> dict:
    """``d`` must be a table (dict) whose keys are all among ``keys``; else ``error`` in one
    line naming the first unknown key and the known ones."""
    if not isinstance(d, dict):
        raise error(f"{where} must be a table, got {excerpt(d)}")
    unknown = [k for k in d if k not in keys]
    if unknown:
        raise error(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(keys)})")
    return d
