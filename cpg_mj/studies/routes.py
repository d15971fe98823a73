"""Routes between modes: which switch the selector makes now.

A switch is made only along pairs ``cpg-mj transitions`` measured safe; a route is the
shortest chain of them (:func:`safe_route`, any number of hops); the selector
(:class:`cpg_mj.studies.controllers.Selector`) takes its first hop.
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
