"""Routes between modes: which switch the selector makes now.

A switch is made only along pairs ``cpg-mj transitions`` measured safe; a route is the
shortest chain of them (:func:`safe_route`, any number of hops). :func:`next_mode` takes
the modes that reach the commanded speed best first and returns the first hop of the
route to the first one that has a route, so the selector never stays in a mode that
cannot reach the command while a safe route to one that can exists.
"""

from __future__ import annotations

from typing import Sequence


def safe_route(safe: set | None, among: Sequence[str], start: str, goal: str) -> list[str] | None:
    """The shortest chain of safe switches from ``start`` to ``goal`` (breadth first, any
    number of hops, ties by ``among``'s order), ``[start, ..., goal]``; None when there is
    none. ``safe`` None: every switch is safe."""
    if start == goal:
        return [start]
    if safe is None:
        return [start, goal]
    prev, frontier = {start: None}, [start]
    while frontier:
        nxt = []
        for a in frontier:
            for b in among:
                if b not in prev and (a, b) in safe:
                    prev[b] = a
                    if b == goal:
                        path = [b]
                        while prev[path[-1]] is not None:
                            path.append(prev[path[-1]])
                        return path[::-1]
                    nxt.append(b)
        frontier = nxt
    return None


def next_mode(table, v: float, cur: str, among: Sequence[str], safe: set | None,
              hysteresis: float) -> str | None:
    """The mode to switch to now, or None to stay: the first hop of a safe route to the
    best mode that reaches ``v`` and beats the current one by more than ``hysteresis``
    (any mode that reaches ``v`` when the current one cannot), trying the modes best
    first; a mode with no safe route is passed over for the next best, so the selector
    never stays in a mode that cannot reach ``v`` while a safe route to one that can exists."""
    here = table.reach(cur, v)
    ranked = sorted(((r[1], -among.index(m), m) for m in among if m != cur
                     for r in [table.reach(m, v)] if r is not None), reverse=True)
    for crit, _, m in ranked:
        if here is not None and crit - here[1] <= hysteresis:
            return None
        path = safe_route(safe, among, cur, m)
        if path is not None:
            return path[1]
    return None
