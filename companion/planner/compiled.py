"""C code generation + gcc for small CasADi Functions, with an on-disk cache.

The planner compiles only the two *point* derivative Functions (one collocation point's Jacobian and
Lagrangian Hessian, ~15k operations): compiled C evaluates them ~6x faster than CasADi's SX virtual
machine.  The shared object is keyed by a hash of the generated source (and flags and CasADi version),
kept in ``$TOWCABLE_CACHE`` or ``~/.cache/towcable/planner``; a rebuild with the same model loads it
without compiling.  Functions are compiled in parallel (one gcc per Function).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

FLAGS = ("-O1", "-fPIC", "-shared")


def cache_dir() -> Path:
    d = Path(os.environ.get("TOWCABLE_CACHE", Path.home() / ".cache" / "towcable" / "planner"))
    try:
        d.mkdir(parents=True, exist_ok=True)
        if os.access(d, os.W_OK):
            return d
    except OSError:
        pass
    d = Path(tempfile.gettempdir()) / f"towcable-planner-{os.getuid()}"
    d.mkdir(parents=True, exist_ok=True)
    return d


def have_compiler() -> bool:
    return shutil.which("gcc") is not None


def compile_functions(fns, flags=FLAGS):
    """[Function] -> [external Function] (compiled, cached).  Returns the input unchanged (CasADi's
    virtual machine evaluates them, ~6x slower) without gcc or when compiling fails."""
    if not have_compiler():
        return list(fns)
    try:
        return _compile(fns, flags)
    except (OSError, RuntimeError) as exc:
        import sys
        print(f"planner: compiling the point derivatives failed ({exc}); using CasADi's VM", file=sys.stderr)
        return list(fns)


def _compile(fns, flags):
    cdir = cache_dir()
    jobs, out = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for fn in fns:
            name = fn.name()
            cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
            cg.add(fn)
            cwd = os.getcwd()
            os.chdir(tmp)
            try:
                cg.generate()
            finally:
                os.chdir(cwd)
            src = Path(tmp) / f"{name}.c"
            key = hashlib.sha1(src.read_bytes() + " ".join(flags).encode() + ca.__version__.encode()).hexdigest()[:16]
            so = cdir / f"{name}_{key}.so"
            if not so.exists():
                part = cdir / f".{name}_{key}.{os.getpid()}.so"
                jobs.append((subprocess.Popen(["gcc", *flags, "-o", str(part), str(src)],
                                              stdout=subprocess.PIPE, stderr=subprocess.PIPE), part, so))
            out.append((name, so))
        for proc, part, so in jobs:
            _, err = proc.communicate()
            if proc.returncode != 0:
                raise RuntimeError(f"gcc failed for {so.name}: {err.decode()[:500]}")
            os.replace(part, so)
    return [ca.external(name, str(so)) for name, so in out]
