"""What the commands share: flag types, the parser that answers bad usage in one line, the
output flags, parameter overrides, warnings, manifests."""
from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys

from ..errors import InputError


def param_pairs(items):
    out = {}
    for it in items or []:
        if "=" not in it:
            raise InputError("--param", f"expected NAME=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:
            raise InputError("--param", f"value of {k!r} is not a number: {v!r}") from None
        if not math.isfinite(out[k.strip()]):
            raise InputError("--param", f"value of {k!r} must be finite, got {v!r}")
    from ..model.params import INT_PARAMS
    return {k: int(v) if k in INT_PARAMS and v == int(v) else v for k, v in out.items()}


def write_manifest(out, inputs, params, seeds, steps, **extra):
    from ..io import write_json
    from ..runs.manifest import make_manifest
    write_json(Path(out) / "manifest.json", make_manifest(" ".join(["physarum-jax", *sys.argv[1:]]), inputs,
                                                          params, seeds, steps, **extra))


def warn_late_events(arena, steps):
    """One line on stderr for sidecar events scheduled after the run's last step."""
    late = sorted({ev["step"] for ev in arena.events if ev["step"] > steps})
    if late:
        where = arena.sidecar or arena.path
        print(f"physarum-jax: warning: {where}: event(s) at step {', '.join(map(str, late))} come after the last "
              f"step ({steps}) and will not happen", file=sys.stderr)


def warn_no_removal(arena, params, window, how):
    """One line on stderr where the lattice leaves no window that can hold more agents than
    ``removal_max``: removal then never fires, so the blob cannot thin."""
    rmax, rmin = float(params.removal_max), float(params.removal_min)
    room = arena.window_room(window)
    if rmin <= 0 and room <= rmax and float(params.adapt_free_share) == 0:   # scaled ranges thin any window
        print(f"physarum-jax: warning: {arena.path}: no {window}x{window} window holds more than {room} passable px, "
              f"so no agent is ever removed (removal_max = {rmax:g}) and the blob cannot thin; {how}",
              file=sys.stderr)


def timing(res):
    """Wall seconds compiling and running (compiling is near 0 from a warm compilation cache)."""
    return {k: round(float(v), 3) for k, v in getattr(res, "timing", {}).items()}


def check_occlusion(n):
    from ..model.params import MAX_OCCLUSION_SAMPLES
    if n is not None and not 0 <= n <= MAX_OCCLUSION_SAMPLES:
        raise InputError("--occlusion", f"must be 0..{MAX_OCCLUSION_SAMPLES} samples per ray (0: sensors see "
                                        f"through walls), got {n}")


def restart(out, args):
    """``--restart``: discard the folder's checkpoint before running."""
    if getattr(args, "restart", False):
        from ..runs.checkpoint import discard
        discard(out)


class UsageError(Exception):
    pass


class Help(argparse.HelpFormatter):
    """Help that shows a flag's default where it has a real one (not None or False)."""

    def _get_help_string(self, action):
        h = action.help or ""
        d = action.default
        if not (d is None or d is False or d is argparse.SUPPRESS) and "%(default)" not in h and \
                "default" not in h and action.option_strings:
            h += " (default: %(default)s)"
        return h


class Parser(argparse.ArgumentParser):
    """Usage errors as one line with a hint, not argparse's usage block; help shows defaults."""

    def __init__(self, *args, **kw):
        kw.setdefault("formatter_class", Help)
        super().__init__(*args, **kw)

    def error(self, message):
        raise UsageError(f"{self.prog}: error: {message} (see {self.prog} --help)")


def int_arg(text):
    """An integer flag's value: every count, step and seed ends up in an int32 (or below)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None
    if not -2 ** 31 < v < 2 ** 31:
        raise argparse.ArgumentTypeError(f"{text} is beyond the 32-bit integer range")
    return v


UNTIL = ("steps", "converged")   # run and plan: run every step of the budget, or stop once converged


def until_arg(text):
    """``--until``: one vocabulary for run and plan; plan's older ``max-steps`` still reads as ``steps``."""
    if text == "max-steps":
        print("physarum-jax: warning: --until max-steps is now --until steps", file=sys.stderr)
        return "steps"
    return text


def lazy(module, name):
    """A command function that imports ``physarum_jax.<module>`` when it runs."""
    def run(args):
        import importlib
        return getattr(importlib.import_module(f"physarum_jax.{module}"), name)(args)
    return run


def output_flags(p, required=True, restart=True, help="output folder"):
    """The flags of a command that writes a folder: ``--out``, ``--restart`` (where it resumes)
    and ``--quiet``."""
    p.add_argument("--out", required=required, help=help)
    if restart:
        p.add_argument("--restart", action="store_true", help="discard the folder's checkpoint and start again")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def check_counts(*pairs):
    """Each (flag, value, least) pair: an InputError naming the flag where value < least."""
    for flag, v, lo in pairs:
        if v < lo:
            raise InputError(flag, f"must be >= {lo}, got {v}")


def check_seeds(n, hint=""):
    """``--seeds``: at most MAX_SEEDS in one command (its seed list is built on the host)."""
    from ..model.rng import MAX_SEEDS
    if n > MAX_SEEDS:
        raise InputError("--seeds", f"at most {MAX_SEEDS} in one command, got {n}" + (f"; {hint}" if hint else ""))


def check_source_radius(r):
    """``--source-radius``: 0..32 px (None: the default)."""
    if r is not None and not 0 <= r <= 32:
        raise InputError("--source-radius", f"must be in 0..32 px, got {r}")
