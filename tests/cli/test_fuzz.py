"""Fuzz test of the command line: malformed and hostile files and options (issue 9).

Every case of ``fuzz_cases.generate()`` (the hand-made classes of the issue plus seeded byte and
JSON mutants of real scenes) runs ``pathtracer.cli.main`` in-process but isolated: a child forked
from this process (which has imported the library) sets a 4 GiB address-space limit, changes to
the case's own temporary folder, sends fds 1 and 2 to files and calls the CLI; a child still
running after 20 s is killed (a failure). Two children run at a time (a child blocked without
using the CPU, e.g. on a FIFO, frees its slot while it waits for its timeout).

The rules checked for every case:

- the exit status is one the case allows, out of the documented ones: 0 success; 1 bad input found
  in a file, a scene or an output path (or a render failure); 2 bad command line (unknown option,
  bad option value, conflicting options). Mutants allow 0 and 1;
- no ``Traceback`` on stdout or stderr, no uncaught exception (recorded as a crash), no signal,
  no ``error: internal error (...)`` line (the CLI's report of a bug: a crash too), no numpy
  ``RuntimeWarning`` ("... encountered in ...": arithmetic on values that should have been refused);
- a non-zero exit prints exactly one line starting with ``error:`` on stderr and nothing else but
  lines starting with ``warning:`` (no click ``Usage:``/``Try`` hint, no ``Error:``, no logging
  noise; blank lines are ignored); it leaves no output file (-o / --preview) behind;
- a successful render leaves a regular EXR whose pixels are finite and >= 0 (and a PNG preview if
  asked for); a successful run of a case marked ``warn_if_ok`` (the input is wrong but may be
  skipped or clamped) printed at least one ``warning:`` line; nothing prints ``error:`` on success;
- no temporary file (``.pathtracer-*``) is left in the case's folders;
- paths that existed before (directories, FIFOs, symlinks, character devices such as /dev/null,
  regular files) have the same kind afterwards, and regular ones the same bytes;
- a secret file outside the scene's folder is never used: cases marked ``secret`` must not produce
  an image showing its red.

All failures are reported together, grouped by class, with the arguments, exit status and the last
lines of stderr. PATHTRACER_FUZZ_CASES=N sets the number of random mutants (default 500),
PATHTRACER_FUZZ_SEED the seed (default 9), PATHTRACER_FUZZ_ONLY=TEXT runs only the cases whose
name contains TEXT, PATHTRACER_FUZZ_JOBS the number of children at a time (default 2) and
PATHTRACER_FUZZ_REPORT=FILE writes every result as JSON.
"""
from __future__ import annotations

import importlib
import io
import json
import logging
import os
import resource
import shutil
import signal
import stat
import sys
import tempfile
import time
import traceback
import warnings

import numpy as np
import pytest

import pathtracer
import pathtracer.cli

from tests.cli import fuzz_cases

TIMEOUT = 20.0
ADDRESS_SPACE = 4 << 30
NUMPY_WARNING = " encountered in "  # "warning: overflow encountered in cast" and the like
INTERNAL = "internal error ("  # the CLI's line for an uncaught exception: a crash, not a clean error
CRASH = 86          # exit status of a child whose CLI call raised (the traceback goes to its stderr)
N_MUTANTS = int(os.environ.get("PATHTRACER_FUZZ_CASES", "500"))
SEED = int(os.environ.get("PATHTRACER_FUZZ_SEED", "9"))
JOBS = int(os.environ.get("PATHTRACER_FUZZ_JOBS", "2"))
ONLY = os.environ.get("PATHTRACER_FUZZ_ONLY", "")

# imported here, once, so that every forked child starts with them loaded (a broken module under
# concurrent edit is imported again, and reported, by the child)
for _module in ("loader", "obj", "gltf", "gltf_data", "textures", "files", "render", "integrator", "accel",
                "exr", "preview", "environment", "lights", "camera", "scene"):
    try:
        importlib.import_module(f"pathtracer.{_module}")
    except Exception:
        pass
try:
    import trimesh.exchange.gltf  # noqa: F401
    import PIL.Image  # noqa: F401
except Exception:
    pass


def _child(case, cwd, out_path, err_path):
    """In the forked child: run the CLI, never return."""
    code = CRASH
    try:
        os.setpgid(0, 0)
        resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))
        os.chdir(cwd)
        for fd, path in ((1, out_path), (2, err_path)):
            target = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(target, fd)
            os.close(target)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.close(null)
        sys.stdin = io.TextIOWrapper(io.FileIO(0, "r", closefd=False))
        sys.stdout = io.TextIOWrapper(io.FileIO(1, "w", closefd=False), encoding="utf-8",
                                      errors="backslashreplace", line_buffering=True)
        sys.stderr = io.TextIOWrapper(io.FileIO(2, "w", closefd=False), encoding="utf-8",
                                      errors="backslashreplace", line_buffering=True)
        sys.__stdout__, sys.__stderr__ = sys.stdout, sys.stderr
        # as in a fresh interpreter: Python's default warning filters, no pytest log handlers
        warnings.resetwarnings()
        for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
            warnings.simplefilter("ignore", category)
        warnings.showwarning = warnings._showwarning_orig
        warnings._showwarnmsg_impl = _showwarnmsg_to_stderr  # undo pytest's recording
        logging.root.handlers = []
        logging.root.setLevel(logging.WARNING)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            pathtracer.cli.main(list(case.args), prog_name="pathtracer")
            code = 0
        except SystemExit as exc:
            if exc.code is None:
                code = 0
            elif isinstance(exc.code, int):
                code = exc.code
            else:  # sys.exit("message"): the interpreter would print it and exit 1
                sys.stderr.write(f"{exc.code}\n")
                code = 1
        except BaseException:
            sys.stderr.write(traceback.format_exc())
            code = CRASH
    except BaseException:
        try:
            os.write(2, traceback.format_exc().encode())
        except BaseException:
            pass
        code = CRASH
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except BaseException:
            pass
        os._exit(code)


def _showwarnmsg_to_stderr(msg):
    """What Python does with a warning when nobody records them: print it to stderr."""
    try:
        sys.stderr.write(warnings._formatwarnmsg(msg))
    except (OSError, AttributeError):
        pass


class Run:
    def __init__(self, case, base):
        self.case = case
        self.base = base                      # holds case/ and the child's stdout/stderr files
        self.root = os.path.join(base, "case")
        self.cwd = os.path.join(self.root, case.cwd)
        self.out_path = os.path.join(base, "stdout.txt")
        self.err_path = os.path.join(base, "stderr.txt")
        self.pid = None
        self.start = None
        self.status = None    # exit status, or None
        self.signal = None
        self.timed_out = False
        self.seconds = 0.0
        self.before = {}      # kept path -> (kind, bytes or None)

    def start_child(self):
        os.makedirs(self.root)
        self.case.setup(self.root)
        for rel in self.case.keep:
            path = self.path(rel)
            self.before[rel] = _snapshot(path)
        pid = os.fork()
        if pid == 0:
            _child(self.case, self.cwd, self.out_path, self.err_path)
        try:
            os.setpgid(pid, pid)
        except OSError:
            pass
        self.pid, self.start = pid, time.monotonic()

    def path(self, rel):
        return rel if os.path.isabs(rel) else os.path.normpath(os.path.join(self.cwd, rel))

    def poll(self) -> bool:
        pid, status = os.waitpid(self.pid, os.WNOHANG)
        if pid == 0:
            if time.monotonic() - self.start > TIMEOUT:
                self.timed_out = True
                self.kill()
                os.waitpid(self.pid, 0)
            else:
                return False
        elif os.WIFSIGNALED(status):
            self.signal = os.WTERMSIG(status)
        else:
            self.status = os.WEXITSTATUS(status)
        self.seconds = time.monotonic() - self.start
        self._reap_group()
        return True

    def kill(self):
        for target in (lambda: os.killpg(self.pid, signal.SIGKILL), lambda: os.kill(self.pid, signal.SIGKILL)):
            try:
                target()
            except OSError:
                pass

    def _reap_group(self):
        try:  # forked render workers of a killed child
            os.killpg(self.pid, signal.SIGKILL)
        except OSError:
            pass

    def text(self, path):
        try:
            with open(path, "rb") as handle:
                return handle.read().decode("utf-8", "backslashreplace")
        except OSError:
            return ""

    def check(self) -> list:
        """The rules of the module docstring: a list of what is wrong (empty: the case passes)."""
        case, problems = self.case, []
        stdout, stderr = self.text(self.out_path), self.text(self.err_path)
        lines = [line for line in stderr.splitlines() if line.strip()]
        if self.timed_out:
            problems.append(f"timeout after {TIMEOUT:.0f} s")
        elif self.signal is not None:
            problems.append(f"killed by signal {self.signal}")
        elif self.status == CRASH:
            problems.append("crash (uncaught exception)")
        elif any(INTERNAL in line for line in lines):
            problems.append("internal error (a bug reported as an error line)")
        elif self.status not in case.expect:
            problems.append(f"exit {self.status}, expected {'/'.join(map(str, sorted(case.expect)))}")
        if "Traceback" in stderr or "Traceback" in stdout:
            problems.append("traceback printed")
        numeric = [line for line in lines if NUMPY_WARNING in line]
        if numeric:  # numpy's RuntimeWarnings are arithmetic gone wrong, never a message to the user
            problems.append(f"numpy warning printed ({numeric[0][:80]!r})")
        finished = not self.timed_out and self.signal is None and self.status != CRASH
        errors = [line for line in lines if line.startswith("error:")]
        others = [line for line in lines if not line.startswith(("error:", "warning:"))]
        if finished and self.status != 0:
            if len(errors) != 1:
                problems.append(f"{len(errors)} 'error:' lines (expected exactly one)")
            if others and "Traceback" not in stderr:
                problems.append(f"stderr lines other than error:/warning: ({others[0][:80]!r})")
        if finished and self.status == 0:
            if errors:
                problems.append("exit 0 but an 'error:' line")
            if case.warn_if_ok and not any(line.startswith("warning:") for line in lines):
                problems.append("bad input accepted without a warning")
        kept = set(case.keep)
        for rel in case.outputs():
            if rel in kept:
                continue
            path = self.path(rel)
            if self.status != 0 or not finished:
                if os.path.lexists(path):
                    problems.append(f"output {rel} left behind after a failure")
        if finished and self.status == 0 and case.command == "render":
            problems += self._check_image()
        if finished and self.status == 0 and case.command == "info" and "triangles" not in stdout:
            problems.append("info exited 0 without listing the scene")
        for rel, (kind, data) in self.before.items():
            now_kind, now_data = _snapshot(self.path(rel))
            if now_kind != kind:
                problems.append(f"{rel} was {kind}, is now {now_kind}")
                if rel == "/dev/null" and now_kind != "char device":
                    _restore_dev_null()
            elif data is not None and now_data != data:
                problems.append(f"{rel} was changed")
        temps = _temp_files([self.root] + list(case.temp_dirs))
        if temps:
            problems.append(f"temporary file(s) left: {', '.join(temps[:3])}")
        return problems

    def _check_image(self) -> list:
        case = self.case
        outs = case.option_values("-o", "--output")
        rel = outs[-1] if outs else os.path.splitext(os.path.basename(case.args[1]))[0] + ".exr"
        path = self.path(rel)
        try:
            mode = os.lstat(path).st_mode
        except OSError:
            return [f"exit 0 but no image {rel}"]
        if not stat.S_ISREG(mode):  # never open a FIFO or a device
            return [f"exit 0 but {rel} is not a regular file"]
        from pathtracer.io.exr import read_exr
        try:
            image, _ = read_exr(path)
        except Exception as exc:
            return [f"exit 0 but {rel} cannot be read ({exc})"]
        problems = []
        if not np.all(np.isfinite(image)):
            problems.append(f"image has {int(np.sum(~np.isfinite(image)))} non-finite values")
        elif np.any(image < 0):
            problems.append(f"image has negative pixels (min {float(image.min()):.3g})")
        if case.secret and image.size and np.all(np.isfinite(image)):
            r, g, b = image[..., 0], image[..., 1], image[..., 2]
            if np.any((r > 1e-3) & (r > 4 * g + 1e-3) & (r > 4 * b + 1e-3)):
                problems.append("the image shows the secret (red) texture from outside the scene folder")
        for rel_png in case.option_values("--preview"):
            png = self.path(rel_png)
            try:
                if not stat.S_ISREG(os.lstat(png).st_mode):
                    problems.append(f"preview {rel_png} is not a regular file")
                else:
                    with open(png, "rb") as handle:
                        if handle.read(4) != b"\x89PNG":
                            problems.append(f"preview {rel_png} is not a PNG")
            except OSError:
                problems.append(f"exit 0 but no preview {rel_png}")
        return problems

    def summary(self, problems) -> str:
        stderr = self.text(self.err_path).rstrip().splitlines()
        tail = "\n".join("      | " + line[:200] for line in stderr[-4:])
        status = "timeout" if self.timed_out else (f"signal {self.signal}" if self.signal else
                                                     ("crash" if self.status == CRASH else self.status))
        return (f"  {self.case.name}\n    args: {' '.join(map(repr, self.case.args))}"
                f"{'  (cwd ' + self.case.cwd + ')' if self.case.cwd != '.' else ''}\n"
                f"    exit: {status}  problems: {'; '.join(problems)}\n{tail}")


def _snapshot(path):
    """(kind, bytes of a small regular file or None); never opens anything but a regular file."""
    try:
        mode = os.lstat(path).st_mode
    except OSError:
        return "missing", None
    for test, name in ((stat.S_ISLNK, "symlink"), (stat.S_ISDIR, "directory"), (stat.S_ISFIFO, "FIFO"),
                       (stat.S_ISCHR, "char device"), (stat.S_ISBLK, "block device"), (stat.S_ISSOCK, "socket")):
        if test(mode):
            return name, None
    with open(path, "rb") as handle:
        return "regular file", handle.read(1 << 20)


def _restore_dev_null():
    try:
        if os.path.lexists("/dev/null"):
            os.unlink("/dev/null")
        os.mknod("/dev/null", 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        os.chmod("/dev/null", 0o666)
    except OSError:
        pass


def _temp_files(folders) -> list:
    found = []
    for folder in folders:
        if folder == "/dev":
            found += [os.path.join(folder, n) for n in os.listdir(folder) if n.startswith(".pathtracer-")]
            continue
        for directory, dirs, files in os.walk(folder):  # does not follow symlinks
            found += [os.path.join(directory, n) for n in dirs + files if n.startswith(".pathtracer-")]
    return found


def _cpu_seconds(pid) -> float:
    try:
        with open(f"/proc/{pid}/stat") as handle:
            fields = handle.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def _idle(run) -> bool:
    """A child blocked for a second without using the CPU (e.g. opening a FIFO): it does not take
    one of the `jobs` slots, so that hung cases wait for their timeout side by side."""
    elapsed = time.monotonic() - run.start
    return elapsed > 1.0 and _cpu_seconds(run.pid) < 0.1 * elapsed


def run_all(cases, workdir, jobs=JOBS, max_idle=8):
    """Run the cases, `jobs` busy children at a time: [(Run, problems)] in case order."""
    pending = list(enumerate(cases))
    running, done = [], {}
    while pending or running:
        busy = sum(1 for _, run in running if not _idle(run))
        while pending and busy < jobs and len(running) < jobs + max_idle:
            index, case = pending.pop(0)
            run = Run(case, os.path.join(workdir, f"{index:05d}"))
            run.start_child()
            running.append((index, run))
            busy += 1
        still = []
        for index, run in running:
            if run.poll():
                done[index] = (run, run.check())
                if not done[index][1]:
                    shutil.rmtree(run.base, ignore_errors=True)
            else:
                still.append((index, run))
        if len(still) == len(running):
            time.sleep(0.005)
        running = still
    return [done[i] for i in sorted(done)]


def _report(results, seconds) -> str:
    failing = [(run, problems) for run, problems in results if problems]
    by_class = {}
    for run, problems in failing:
        by_class.setdefault(run.case.klass, []).append((run, problems))
    lines = [f"{len(failing)} of {len(results)} fuzz cases fail ({seconds:.0f} s, seed {SEED}, "
             f"{N_MUTANTS} mutants); by class:"]
    for klass, items in sorted(by_class.items(), key=lambda kv: -len(kv[1])):
        lines.append(f"- {klass}: {len(items)}")
    for klass, items in sorted(by_class.items()):
        lines.append(f"\n[{klass}] {len(items)} failing")
        for run, problems in items:
            lines.append(run.summary(problems))
    return "\n".join(lines)


def _write_json(results, path):
    rows = []
    for run, problems in results:
        rows.append({"klass": run.case.klass, "name": run.case.name, "args": run.case.args,
                     "cwd": run.case.cwd, "status": run.status, "signal": run.signal,
                     "timeout": run.timed_out, "seconds": round(run.seconds, 3), "problems": problems,
                     "stderr": run.text(run.err_path)[-2000:] if problems else ""})
    with open(path, "w") as handle:
        json.dump(rows, handle, indent=1)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="the fuzz test forks a child per case")
def test_fuzz_cli():
    cases = fuzz_cases.generate(N_MUTANTS, SEED)
    if ONLY:
        cases = [c for c in cases if ONLY in c.name]
    assert cases, "no fuzz case selected"
    workdir = tempfile.mkdtemp(prefix="pathtracer-fuzz-")
    start = time.monotonic()
    try:
        results = run_all(cases, workdir)
        seconds = time.monotonic() - start
        if os.environ.get("PATHTRACER_FUZZ_REPORT"):
            _write_json(results, os.environ["PATHTRACER_FUZZ_REPORT"])
        print(f"\n{len(results)} fuzz cases in {seconds:.1f} s")
        if any(problems for _, problems in results):
            pytest.fail(_report(results, seconds), pytrace=False)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
