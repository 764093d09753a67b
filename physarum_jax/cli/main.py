"""Command line: ``physarum-jax run | plan | optimum | reproduce | bench | sweep | study | tune | cache``.

One module per command holds its parser (``add_parser``) and its body; this one builds the
parser from them, takes the options accepted anywhere on the line, and turns errors into one
line and an exit status."""
from __future__ import annotations

import os
import sys

from ..errors import INTERRUPTED, FaultError, InputError
from . import cache, optimum, plan, run, studies
from .common import Parser, UsageError


def version():
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("physarum-jax")
    except PackageNotFoundError:   # run from a source tree that is not installed
        return "unknown"


def build_parser():
    p = Parser(prog="physarum-jax", description=__doc__.replace("``", ""),
                                epilog="physarum-jax --host-devices N CMD ... shards batches over N CPU devices "
                                       "(one run per device; a larger batch runs in groups of N)")
    p.add_argument("--version", action="version", version=f"physarum-jax {version()}")
    p.add_argument("--host-devices", metavar="N",
                   help="split the CPU into N XLA devices (accepted anywhere; default: one per core)")
    p.add_argument("--coordinator", metavar="HOST:PORT",
                   help="several processes (jax.distributed): process 0's address; with --num-processes and "
                        "--process-id, accepted anywhere; each process runs the same command (docs/cli.md)")
    p.add_argument("--num-processes", metavar="N", help="several processes: how many")
    p.add_argument("--process-id", metavar="K", help="several processes: this one's rank, 0 .. N-1")
    sub = p.add_subparsers(dest="cmd", required=True)
    for command in (run, plan, optimum, studies, cache):
        command.add_parser(sub)
    return p


_DISTRIBUTED = ("--coordinator", "--num-processes", "--process-id")


def host_devices(n=None):
    """Split the CPU into ``n`` XLA devices (default: one per core), so that a batch shards over
    them.  Only the CPU platform reads the flag, and only when JAX starts its backend, so call
    this before any computation."""
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               f" --xla_force_host_platform_device_count={n or os.cpu_count() or 1}").strip()


def _host_devices(argv):
    """``--host-devices N`` (anywhere on the line): split the CPU into N XLA devices so that
    batches shard over them; one run per device fills the cores best (docs/performance.md).
    Must act before JAX starts its backend.  Also lets ``--start -1,0`` be read as a value,
    and takes the several-process options (:func:`_distributed`) from anywhere on the line."""
    argv = list(sys.argv[1:] if argv is None else argv)
    out, i, dist = [], 0, {}
    while i < len(argv):
        tok = argv[i]
        name = tok.split("=", 1)[0]
        if name in _DISTRIBUTED:
            dist[name] = tok.split("=", 1)[1] if "=" in tok else (argv[i + 1] if i + 1 < len(argv) else "")
            i += 1 if "=" in tok else 2
            continue
        if tok == "--host-devices" or tok.startswith("--host-devices="):
            n = tok.split("=", 1)[1] if "=" in tok else (argv[i + 1] if i + 1 < len(argv) else "")
            i += 1 if "=" in tok else 2
            if not n.isdigit() or int(n) < 1:
                raise InputError("--host-devices", f"expected a positive integer, got {n!r}")
            host_devices(int(n))
            continue
        if tok in ("--start", "--goal") and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(tok)
        i += 1
    if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
        host_devices()   # fast by default: one XLA:CPU device per core (docs/performance.md)
    if dist:
        _distributed(dist)
    return out


def _distributed(opts):
    """Join a jax.distributed job: ``jax.devices()`` then lists every process's devices and
    batches shard over all of them (batch.to_host gives each process the whole result)."""
    missing = [k for k in _DISTRIBUTED if not opts.get(k)]
    if missing:
        raise InputError(missing[0], "several processes need --coordinator, --num-processes and --process-id")
    addr = opts["--coordinator"]
    host, _, port = addr.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError("--coordinator", f"expected HOST:PORT, got {addr!r}")
    n, k = opts["--num-processes"], opts["--process-id"]
    if not n.isdigit() or int(n) < 1:
        raise InputError("--num-processes", f"expected a positive integer, got {n!r}")
    if not k.isdigit() or int(k) >= int(n):
        raise InputError("--process-id", f"expected an integer in 0..{int(n) - 1}, got {k!r}")
    import jax
    jax.config.update("jax_cpu_collectives_implementation", "gloo")   # CPU devices across processes
    jax.distributed.initialize(addr, num_processes=int(n), process_id=int(k))


def _interrupted(console):
    """One line and exit status 130 at any moment.  From the console command, leave at once
    (``os._exit``): tearing the interpreter down under JAX's running threads can crash it, and
    every output is written atomically, so nothing is left half-written."""
    print(INTERRUPTED, file=sys.stderr)
    if console:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    return 130


def main(argv=None):
    console = argv is None   # the console command's Ctrl-C: console.py
    try:
        try:
            argv = _host_devices(argv)
        except InputError as e:
            print(f"physarum-jax: error: {e}", file=sys.stderr)
            return 2
        try:
            args = build_parser().parse_args(argv)
        except UsageError as e:
            print(e, file=sys.stderr)
            return 2
        try:
            args.func(args)
        except InputError as e:
            print(f"physarum-jax: error: {e}", file=sys.stderr)
            return 2
        except FaultError as e:   # the machine, not the input: a full disk, an unwritable file
            print(f"physarum-jax: error: {e}", file=sys.stderr)
            return 1
    except KeyboardInterrupt:
        return _interrupted(console)
    return 0
