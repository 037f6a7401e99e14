"""Run many small cases of one entry point, each in its own forked child: crash-contained and fast.

The bad-input corpora (tests/test_hardening_*.py) feed hundreds of damaged files to walkcap. A
fresh interpreter per case costs 0.3-2 s on a loaded 2-core machine (Python, numpy, PyAV, usd-core
imports); a fork of a server that has imported them once costs milliseconds, and still contains a
crash of the interpreter (a signal), a hang (killed at its timeout) or an exhausted address
space to that one case, which is what the corpus must detect.

    python -m tests.support.forkrun ENTRY CASES.json OUT.jsonl [--preload MOD,...] [--commands A,B]

ENTRY is `module:function`, called as `function(argv) -> int` in the child (pipeline.cli:main,
pipeline.decode_worker:_child). CASES.json is a list of {"id", "argv", "timeout", "address_space" (optional)}; OUT.jsonl
gets one line per case: {"id", "rc", "signal", "timeout", "stdout", "stderr", "seconds"}, where
`rc` is the exit status (None when killed) and stdout/stderr are what the child wrote on its file
descriptors 1 and 2 (C++ diagnostics included, not only Python's sys.stderr).

Fork safety: the server must hold no threads when it forks (a forked child inherits a locked
mutex of a thread that does not exist in it). OpenBLAS and usd-core's work pool start threads on
import, so the server runs with OPENBLAS_NUM_THREADS=1 and PXR_WORK_THREAD_LIMIT=1 (`run_cases`
sets them) and checks that it is single-threaded before each fork. Mitsuba is not imported by the
server: a child that gets as far as rendering imports it itself.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ADDRESS_SPACE_BYTES = 16 << 30
"""Per-case address-space limit (a forged size that asks for more fails in the child, contained)."""


def _threads() -> int:
    return len(os.listdir("/proc/self/task"))


def _child(entry, argv: list[str], out_fd: int, err_fd: int, cpu_s: int, address_space: int) -> None:
    """In the forked child: limits, fds 1/2 to files, run the entry point, exit without cleanup."""
    code = 1
    try:
        os.setpgid(0, 0)  # the parent kills the whole group on a timeout (a child's own children too)
        resource.setrlimit(resource.RLIMIT_AS, (address_space, address_space))
        resource.setrlimit(resource.RLIMIT_CPU, (cpu_s, cpu_s + 5))
        os.dup2(out_fd, 1)
        os.dup2(err_fd, 2)
        sys.stdout = os.fdopen(1, "w", buffering=1, closefd=False)
        sys.stderr = os.fdopen(2, "w", buffering=1, closefd=False)
        try:
            code = int(entry(list(argv)) or 0)
        except SystemExit as exc:  # argparse
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
        except BaseException:  # noqa: BLE001  (the entry point let an exception out: what the corpus looks for)
            import traceback

            traceback.print_exc()
            code = 1
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(code)


def serve(entry_name: str, cases: list[dict], out_path: Path) -> None:
    module_name, func_name = entry_name.split(":")
    entry = getattr(importlib.import_module(module_name), func_name)
    with open(out_path, "w", encoding="utf-8") as out:
        for case in cases:
            if _threads() != 1:
                raise RuntimeError(f"forkrun server has {_threads()} threads; forking it is unsafe")
            timeout = float(case.get("timeout", 60))
            with tempfile.TemporaryFile() as fo, tempfile.TemporaryFile() as fe:
                t0 = time.monotonic()
                pid = os.fork()
                if pid == 0:
                    _child(entry, case["argv"], fo.fileno(), fe.fileno(), int(timeout) + 5,
                           int(case.get("address_space", ADDRESS_SPACE_BYTES)))
                status, timed_out = None, False
                while True:
                    done, st = os.waitpid(pid, os.WNOHANG)
                    if done:
                        status = st
                        break
                    if time.monotonic() - t0 > timeout:
                        timed_out = True
                        try:
                            os.killpg(pid, signal.SIGKILL)
                        except ProcessLookupError:
                            pass
                        _, status = os.waitpid(pid, 0)
                        break
                    time.sleep(0.002)
                seconds = time.monotonic() - t0
                fo.seek(0)
                fe.seek(0)
                rec = {
                    "id": case["id"],
                    "rc": os.WEXITSTATUS(status) if os.WIFEXITED(status) else None,
                    "signal": os.WTERMSIG(status) if os.WIFSIGNALED(status) else None,
                    "timeout": timed_out,
                    "stdout": fo.read().decode("utf-8", "replace")[-4000:],
                    "stderr": fe.read().decode("utf-8", "replace")[-4000:],
                    "seconds": round(seconds, 4),
                }
            out.write(json.dumps(rec) + "\n")
            out.flush()


def run_cases(
    entry: str,
    cases: list[dict],
    work: Path,
    preload: tuple[str, ...] = (),
    commands: tuple[str, ...] = (),
    env: dict | None = None,
    timeout: float = 600,
) -> dict[str, dict]:
    """Run `cases` through a fork server in a fresh interpreter; returns the records by case id.

    `preload`: modules the server imports before forking (so children start warm); an entry
    `module:function` also calls that function once (a warm-up that must leave no thread behind).
    `commands`: restrict pipeline.cli's COMMANDS to these (cli.main imports every command's
    module to build its parser; a corpus about `check` need not depend on the others).
    """
    work.mkdir(parents=True, exist_ok=True)
    cases_path = work / "cases.json"
    out_path = work / "results.jsonl"
    cases_path.write_text(json.dumps(cases), encoding="utf-8")
    e = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
             PXR_WORK_THREAD_LIMIT="1", PYTHONWARNINGS="ignore", **(env or {}))
    cmd = [sys.executable, "-m", "tests.support.forkrun", entry, str(cases_path), str(out_path)]
    if preload:
        cmd += ["--preload", ",".join(preload)]
    if commands:
        cmd += ["--commands", ",".join(commands)]
    proc = subprocess.run(cmd, check=False, cwd=REPO, env=e, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"forkrun server failed ({proc.returncode}): {proc.stderr[-2000:]}")
    records = [json.loads(line) for line in out_path.read_text(encoding="utf-8").splitlines()]
    return {r["id"]: r for r in records}


def warm_render() -> None:
    """Warm-up for corpora that render: probe the scalar Mitsuba variant once (in a child of its
    own, so no thread is left here); the forked children inherit the answer."""
    from renders.variants import choose_variant

    choose_variant("scalar_rgb")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("entry")
    ap.add_argument("cases")
    ap.add_argument("out")
    ap.add_argument("--preload", default="")
    ap.add_argument("--commands", default="")
    args = ap.parse_args(argv)
    for name in filter(None, args.preload.split(",")):
        module_name, _, func = name.partition(":")
        module = importlib.import_module(module_name)
        if func:  # a warm-up call, e.g. renders.variants:warm (probes run in children of their own)
            getattr(module, func)()
    if args.commands:
        from pipeline import cli

        cli.COMMANDS = {k: v for k, v in cli.COMMANDS.items() if k in args.commands.split(",")}
    serve(args.entry, json.loads(Path(args.cases).read_text(encoding="utf-8")), Path(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
