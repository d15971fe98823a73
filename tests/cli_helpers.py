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


# ---------------------------------------------------------------- `python -m cpg_mj` forked
_ZYGOTE = r"""
import gc, json, os, runpy, sys
import cpg_mj, cpg_mj.cli  # what every `python -m cpg_mj` imports before it parses its arguments
print("ready", flush=True)
for line in sys.stdin:
    job = json.loads(line)
    sys.stdout.flush()
    sys.stderr.flush()
    gc.freeze()  # the child's collector leaves the inherited objects alone: far fewer copied pages
    pid = os.fork()
    if pid == 0:  # the child: a process of its own, which ends the way `python -m cpg_mj` ends
        for fd, path, flags in ((0, os.devnull, os.O_RDONLY),
                                (1, job["stdout"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC),
                                (2, job["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC)):
            os.dup2(os.open(path, flags, 0o600), fd)
        sys.stdin = open(os.devnull)
        os.chdir(job["cwd"])
        sys.argv = ["-m", *job["argv"]]
        runpy.run_module("cpg_mj", run_name="__main__", alter_sys=True)
        sys.exit(0)
    print(json.dumps({"pid": pid}), flush=True)
    _, status = os.waitpid(pid, 0)
    print(json.dumps({"returncode": os.waitstatus_to_exitcode(status)}), flush=True)
"""


class ForkedCli:
    """``python -m cpg_mj ARGS`` as a process of its own per command, forked from one Python
    process that imported cpg_mj once (a fresh interpreter spends about 2.5 s importing
    MuJoCo, SciPy and Matplotlib before it reads its first argument).

    Each command is a separate child process: its own exit status (``sys.exit`` or an
    uncaught exception, ended by the interpreter as in ``python -m``), its own stdout and
    stderr at the file-descriptor level (so output printed by C code, warnings and
    tracebacks are seen), its own working folder and nothing shared with the other
    commands. What it does not repeat is the start of the interpreter and the import of
    the package: the tests of that use fresh processes (``subprocess.run``).
    """

    def __init__(self, tmp_dir):
        import subprocess
        import sys

        self.tmp = tmp_dir
        self.n = 0
        self.proc = subprocess.Popen([sys.executable, "-c", _ZYGOTE], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        assert self.proc.stdout.readline().strip() == "ready"

    def _line(self, timeout):
        import json
        import selectors

        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            if not sel.select(timeout):
                return None
        line = self.proc.stdout.readline()
        assert line, "the forking process ended"
        return json.loads(line)

    def run(self, *args, cwd=None, timeout=300):
        """Like ``subprocess.run([sys.executable, "-m", "cpg_mj", *args], capture_output=True,
        text=True, cwd=cwd, timeout=timeout)``: a :class:`subprocess.CompletedProcess`."""
        import json
        import os
        import signal
        import subprocess

        self.n += 1
        out, err = self.tmp / f"{self.n}.out", self.tmp / f"{self.n}.err"
        argv = [str(a) for a in args]
        self.proc.stdin.write(json.dumps({"argv": argv, "cwd": str(cwd or os.getcwd()), "stdout": str(out),
                                          "stderr": str(err)}) + "\n")
        self.proc.stdin.flush()
        pid = self._line(60)["pid"]
        done = self._line(timeout)
        if done is None:
            os.kill(pid, signal.SIGKILL)
            self._line(60)
            raise subprocess.TimeoutExpired(["cpg_mj", *argv], timeout)
        return subprocess.CompletedProcess(["cpg_mj", *argv], done["returncode"], out.read_text(), err.read_text())

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=60)
