"""A work function that says where it ran, for :mod:`core.workers`' processes
(tests/test_addon_workers.py).  Importable without bpy: the workers find it on the caller's
``sys.path`` (pytest puts ``tests/`` there), as they find the core's own factories."""
import os
import sys
import time


def where(state, pause):
    """``factory(state, pause)`` of a :class:`core.workers.Job`: each item sleeps ``pause`` s
    (long enough for a worker to answer before the caller takes the item back) and returns
    which process ran it and how that process loaded the core."""
    core_name = type(state).__module__.rpartition(".")[0]     # "<root>.core" of core.state

    def fn(item):
        time.sleep(pause)
        core = sys.modules[core_name]
        root = sys.modules.get(core_name.rpartition(".")[0])
        return {"item": item, "pid": os.getpid(), "core": core.__name__, "core_file": core.__file__,
                "root_file": getattr(root, "__file__", None),
                "root_register": hasattr(root, "register"),
                "bpy": "bpy" in sys.modules}
    return fn


def paced(state, pauses):
    """``factory(state, pauses)``: item ``i`` sleeps ``pauses[i]`` s and returns ``(i, pid)``
    (tests/test_parallel.py: who computed which item, on a schedule set by the test)."""
    def fn(item):
        time.sleep(pauses[item])
        return item, os.getpid()
    return fn
