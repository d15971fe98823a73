import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


SLOW_MODULES = ("test_evaluate", "test_scenarios", "test_describe", "test_sweep", "test_drive_cluster", "test_tune",
                "test_robot_once", "test_reliability", "test_reliability3", "test_render_fallback", "test_transitions",
                "test_reproducibility", "test_network_properties")
"""Modules of long tests (clusters, searches, processes): handed out first, so that the
workers end on the many short tests rather than one waiting for the other's long one."""


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """With pytest-xdist's ``--dist loadgroup`` (pyproject.toml), the tests of a module that
    share one of its module-scoped fixtures (an evaluation, a sweep, videos, ...) run on one
    worker, one after another, so the fixture is made once rather than once per worker (and
    again whenever another module's test came in between). Without xdist the mark does
    nothing. The modules of SLOW_MODULES come first (each module's tests stay together and
    in their order).

    A test marked ``xdist_group`` in its file keeps that group: ``local-dask-cluster`` marks
    every test that starts a local Dask cluster (in this process or in a ``cpg-mj sweep``
    it runs), so that no two run at once: a second cluster finds the first one's HTTP port
    (8787) taken and Dask prints a warning on stderr, which the tests that want exactly one
    stderr line would count."""
    items.sort(key=lambda item: item.module.__name__ not in SLOW_MODULES)
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None or item.get_closest_marker("xdist_group") is not None:
            continue
        for name in item.fixturenames:
            defs = info.name2fixturedefs.get(name) or ()
            # baseid: where the fixture is defined; "" for pytest's and plugins' own
            if defs and defs[-1].scope == "module" and defs[-1].baseid:
                item.add_marker(pytest.mark.xdist_group(item.module.__name__))
                break


@pytest.fixture(scope="session")
def forked_cli(tmp_path_factory):
    """``forked_cli.run(*args, cwd=None, timeout=300)``: ``python -m cpg_mj ARGS`` in a child
    process of its own, forked from one that imported cpg_mj once (see cli_helpers.ForkedCli)."""
    from cli_helpers import ForkedCli

    cli = ForkedCli(tmp_path_factory.mktemp("forked_cli"))
    yield cli
    cli.close()
