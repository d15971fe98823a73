"""Helpers for running ``cpg-mj`` in-process in the tests."""

from cpg_mj.cli import main


def run(capsys, *argv):
    """``cpg-mj argv`` in-process: (exit status, stdout, stderr)."""
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def one_line_error(err: str) -> str:
    """The one ``cpg-mj: error: ...`` line of a refusal (and that it is the only line)."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("cpg-mj: error: ") and "Traceback" not in err, err
    assert len(lines[0]) <= 500, len(lines[0])
    return lines[0]
