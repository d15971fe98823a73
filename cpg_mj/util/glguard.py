"""Keep ``import mujoco`` working when its OpenGL backend cannot load.

MuJoCo's Python package imports an OpenGL backend chosen by ``MUJOCO_GL`` while it is
imported (``mujoco.rendering.classic.gl_context``). It survives an ``ImportError`` there
(rendering is then unavailable) but not other exceptions: an invalid ``MUJOCO_GL`` value
raises ``RuntimeError`` and ``MUJOCO_GL=osmesa`` without libOSMesa raises PyOpenGL's
``AttributeError``, so ``import mujoco`` itself fails and with it the physics, which needs
no OpenGL at all.

:func:`install` puts a finder on ``sys.meta_path`` that wraps the loading of that one
module and turns any exception escaping it into an ``ImportError``, which MuJoCo already
handles. Nothing changes when the backend loads. The reason is kept in
:data:`IMPORT_ERROR` so that :func:`cpg_mj.output.render.gl_problem` can report it on one line.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys

GL_MODULES = ("mujoco.rendering.classic.gl_context",)
"""MuJoCo's modules that import an OpenGL backend at import time."""

IMPORT_ERROR: str | None = None
"""Why MuJoCo's OpenGL backend failed to import, or None."""


class _Loader(importlib.abc.Loader):
    def __init__(self, real):
        self.real = real

    def create_module(self, spec):
        return self.real.create_module(spec)

    def exec_module(self, module):
        global IMPORT_ERROR
        if IMPORT_ERROR is not None:  # failed once: do not run the backend's import again
            raise ImportError(f"MuJoCo's OpenGL backend failed to load: {IMPORT_ERROR}")
        try:
            self.real.exec_module(module)
        except ImportError:
            raise
        except Exception as e:  # noqa: BLE001 - anything else would break `import mujoco`
            IMPORT_ERROR = " ".join(f"{type(e).__name__}: {e}".split())
            raise ImportError(f"MuJoCo's OpenGL backend failed to load: {IMPORT_ERROR}") from e


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if fullname not in GL_MODULES:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        if spec is None or spec.loader is None:
            return spec
        spec.loader = _Loader(spec.loader)
        return spec


def install() -> None:
    """Install the guard (once), before anything imports mujoco."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
