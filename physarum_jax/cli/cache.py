"""``physarum-jax cache info | clear``: the store of compiled programs and optima."""
from __future__ import annotations

import json


def add_parser(sub):
    c = sub.add_parser("cache", help="the compiled-program and optimum store: info, or clear it",
                       epilog="the folder is $PHYSARUM_JAX_CACHE (default ~/.cache/physarum-jax/xla); its size cap "
                              "is $PHYSARUM_JAX_CACHE_MAX (default 4G), least recently used entries evicted first")
    c.add_argument(
        "action", choices=["info", "clear"], help="info: folder, entries, size, cap; clear: remove every entry"
    )
    c.set_defaults(func=cmd_cache)


def cmd_cache(args):
    """``cache info``: the store's folder, entries, size and cap; ``cache clear``: empty it."""
    from ..runs import store
    from ..runs.compile_cache import default_dir
    folder = default_dir()
    if folder is None:
        print(json.dumps({"path": None, "note": "PHYSARUM_JAX_CACHE=off: nothing is stored"}))
        return
    if args.action == "clear":
        gone = store.clear(folder)
        print(f"removed {gone['entries']} entries ({gone['bytes'] / 1e6:.1f} MB) from {folder}")
        return
    print(json.dumps(store.info(folder), indent=1))
