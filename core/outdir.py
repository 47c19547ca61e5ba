"""Whole-run output folders (issue 10 §7-8): a folder always holds one whole run, old or new.

A run writes every file into a *staging* folder beside the target (same parent, hence the same
file system) and only then swaps it in:

* Linux: ``renameat2(RENAME_EXCHANGE)`` swaps the two folders in one atomic step; the staging
  path then holds the old run, which is removed.
* elsewhere: target → ``.<name>.pathwarp-old-<run>``, staging → target, then the old folder is
  removed.  A crash between the two renames leaves the previous run whole in the ``-old``
  folder; the next :func:`check` of that target puts it back.

A failure before the swap (a file that cannot be written, a full disk, a cancel, a killed
process) leaves the target untouched; the staging folder is removed (or, after a kill, by the
next run of that target).

The folder belongs to Path Warp.  Two writers share it — the compute (``passes``: ``<pass>.exr``,
``<pass>.png``, ``report.json``) and the error report (``error_report``: ``error_report.csv``,
``.json``, ``.png``) — so a run carries the *other* writer's last run over into its staging
folder (hard links, else copies) and one writer never removes the other's files.  Each writer's
manifest (``report.json``, ``error_report.json``) lists its files and says which run wrote them
(``"run": {"id", "kind", "started", "finished", "files"}``).  A folder that holds anything else
(the user's own files, sub-folders) is refused by :func:`check`: it is never swapped away.

No bpy here; :func:`check` is what the add-on calls before any work (``operators/output.py``).
"""
from __future__ import annotations

import ctypes
import json
import os
import shutil
import sys
import tempfile
import time
import uuid

MANIFESTS = {"passes": "report.json", "error_report": "error_report.json"}
FIXED = {"error_report": ("error_report.csv", "error_report.json", "error_report.png")}
TAG = ".pathwarp-"          # staging / old folders: .<name>.pathwarp-new-<pid>-xxxx, -old-<run>


class OutputFolderError(OSError):
    """The output folder cannot hold a run; the message names the folder and says why."""


def new_run_id() -> str:
    """A sortable id: UTC time to the second and 8 random hex digits."""
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime()) + "-" + uuid.uuid4().hex[:8]


def now_iso() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


# ------------------------------------------------------------------------------ ownership
_LEGACY_KEYS = {"passes": ("passes", "settings"), "error_report": ("rows", "reference")}


def _manifest(folder, kind):
    """The ``kind`` writer's manifest in ``folder`` when it is recognisably Path Warp's (its
    ``run`` names the kind, or — written before runs were recorded — it has that writer's keys);
    a stranger's ``report.json`` is not ours and is never removed."""
    try:
        with open(os.path.join(folder, MANIFESTS[kind])) as f:
            doc = json.load(f)
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict):
        return None
    run = doc.get("run")
    if isinstance(run, dict):
        return doc if run.get("kind") == kind else None
    return doc if all(k in doc for k in _LEGACY_KEYS[kind]) else None


def owned_files(folder, kind) -> set:
    """Names in ``folder`` that the last ``kind`` run wrote (from its manifest; manifests written
    before runs were recorded are read from their ``passes`` / ``files`` entries)."""
    names = set()
    doc = _manifest(folder, kind)
    if doc is not None:
        names.add(MANIFESTS[kind])
        run = doc.get("run")
        if isinstance(run, dict) and isinstance(run.get("files"), list):
            names |= {str(n) for n in run["files"]}
        elif kind == "passes" and isinstance(doc.get("passes"), dict):
            names |= {f"{p}{ext}" for p in doc["passes"] for ext in (".exr", ".png")}
        elif kind == "error_report" and isinstance(doc.get("files"), dict):
            names |= {str(n) for n in doc["files"].values() if n}
    names |= set(FIXED.get(kind, ()))
    present = set(os.listdir(folder))
    return {n for n in names if n in present and os.path.basename(n) == n
            and os.path.isfile(os.path.join(folder, n))}


def foreign_entries(folder) -> list:
    """Entries of ``folder`` that no Path Warp writer owns (sorted)."""
    ours = set()
    for kind in MANIFESTS:
        ours |= owned_files(folder, kind)
    return sorted(n for n in os.listdir(folder) if n not in ours)


# ------------------------------------------------------------------------------ checks
def _nearest_existing(path):
    p = path
    while not os.path.lexists(p):
        parent = os.path.dirname(p)
        if parent == p:
            break
        p = parent
    return p


def _probe_dir(folder, what):
    """Create and remove a file in ``folder``: the only test of writability that tells the truth
    (permissions, read-only mounts, ACLs, immutable flags, running as root)."""
    try:
        fd, p = tempfile.mkstemp(prefix=".pathwarp-probe-", dir=folder)
        os.close(fd)
        os.remove(p)
    except OSError as e:
        raise OutputFolderError(f"{what} '{folder}' is not writable ({e.strerror or e})") from None


def _stale(name):
    """A staging folder of a process that is gone (POSIX: its pid is in the name)."""
    parts = name.split(TAG + "new-", 1)
    if len(parts) != 2 or os.name != "posix":
        return False
    try:
        pid = int(parts[1].split("-", 1)[0])
    except ValueError:
        return False
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    return False


def _tidy(target):
    """Put back a run left in ``-old`` by an interrupted two-rename swap; remove stale staging."""
    parent, name = os.path.split(target)
    if not os.path.isdir(parent):
        return
    mine = sorted(n for n in os.listdir(parent) if n.startswith(f".{name}{TAG}"))
    old = [n for n in mine if n.startswith(f".{name}{TAG}old-")]
    if old and not os.path.lexists(target):
        try:
            os.rename(os.path.join(parent, old[-1]), target)
            old = old[:-1]
        except OSError:
            pass
    for n in old + [n for n in mine if _stale(n)]:
        shutil.rmtree(os.path.join(parent, n), ignore_errors=True)


def check(out_dir: str) -> str:
    """Can ``out_dir`` take a whole run?  Returns its real absolute path; raises
    :class:`OutputFolderError` (the folder and the reason) when it cannot: a path under a file, a
    file in its place, a folder that is not writable (or whose parent is not: the swap renames
    in the parent), a mount point or the root, or a folder holding files that are not Path
    Warp's.  Nothing is created (a probe file is made and removed)."""
    if not out_dir:
        raise OutputFolderError("no output folder given")
    target = os.path.realpath(os.path.abspath(os.path.expanduser(out_dir)))
    parent = os.path.dirname(target)
    if parent == target or os.path.ismount(target):
        raise OutputFolderError(f"output folder '{target}' is a mount point or the root of a "
                                f"file system: give a folder inside it")
    _tidy(target)
    base = _nearest_existing(parent)
    if not os.path.isdir(base):
        raise OutputFolderError(f"output folder '{target}' is under '{base}', which is a file, "
                                f"not a folder")
    if os.path.lexists(target):
        if not os.path.isdir(target):
            raise OutputFolderError(f"output folder '{target}' is a file, not a folder")
        foreign = foreign_entries(target)
        if foreign:
            shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
            raise OutputFolderError(
                f"output folder '{target}' holds files that are not Path Warp outputs ({shown}); "
                f"a run replaces the folder as a whole, so give an empty or new folder (or one "
                f"that only Path Warp writes to)")
        _probe_dir(target, "output folder")
    _probe_dir(base, "folder" if base != parent else "the output folder's parent")
    return target


# ------------------------------------------------------------------------------ swapping
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a, b) -> bool:
    """Atomically swap two paths (Linux ``renameat2``); False when the system cannot."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (22, 38, 95):            # EINVAL / ENOSYS / EOPNOTSUPP: the file system cannot
        return False
    raise OSError(err, os.strerror(err), b)


def _carry(src, dst, name):
    s, d = os.path.join(src, name), os.path.join(dst, name)
    try:
        os.link(s, d)
    except OSError:
        shutil.copy2(s, d)


class Run:
    """One writer's run into ``out_dir``, as a context manager::

        with Run(out_dir, "passes") as run:
            write_exr(run.path("radiance.exr"), img)
            doc["run"] = run.info()            # the manifest last, with the list of files
            json.dump(doc, open(run.path("report.json"), "w"))
        # leaving the block without an exception swaps the folder in; with one, nothing changes

    :attr:`target` is the folder's real path; :attr:`id` the run id.
    """

    def __init__(self, out_dir: str, kind: str):
        if kind not in MANIFESTS:
            raise ValueError(f"unknown output kind {kind!r}")
        self.kind = kind
        self.target = check(out_dir)
        self.id = new_run_id()
        self.started = now_iso()
        self.files: list = []
        parent, name = os.path.split(self.target)
        os.makedirs(parent, exist_ok=True)
        self.staging = tempfile.mkdtemp(prefix=f".{name}{TAG}new-{os.getpid()}-", dir=parent)

    def path(self, name: str) -> str:
        """Where to write file ``name`` of this run (in the staging folder)."""
        if os.path.basename(name) != name or not name:
            raise ValueError(f"output file name {name!r} must be a plain file name")
        if name not in self.files:
            self.files.append(name)
        return os.path.join(self.staging, name)

    def discard(self, name: str):
        """Not part of this run after all (removed from the staging folder if written)."""
        if name in self.files:
            self.files.remove(name)
        p = os.path.join(self.staging, name)
        if os.path.exists(p):
            os.remove(p)

    def info(self) -> dict:
        """The manifest's ``run`` entry: id, kind, start and finish time, every file of the run
        (the manifest included)."""
        files = list(self.files)
        if MANIFESTS[self.kind] not in files:
            files.append(MANIFESTS[self.kind])
        return {"id": self.id, "kind": self.kind, "started": self.started, "finished": now_iso(),
                "files": files}

    def final_path(self, name: str) -> str:
        return os.path.join(self.target, name)

    # --------------------------------------------------------------------------
    def commit(self):
        missing = [n for n in self.files if not os.path.isfile(os.path.join(self.staging, n))]
        if missing:
            raise OutputFolderError(f"run {self.id}: {', '.join(missing)} were not written")
        target = self.target
        exists = os.path.isdir(target)
        if exists:
            foreign = foreign_entries(target)
            if foreign:
                raise OutputFolderError(f"output folder '{target}' now holds files that are not Path "
                                        f"Warp outputs ({', '.join(foreign[:3])}): nothing replaced")
            for kind in MANIFESTS:
                if kind != self.kind:
                    for n in owned_files(target, kind):
                        if n not in self.files:
                            _carry(target, self.staging, n)
        os.chmod(self.staging, 0o777 & ~_umask())      # mkdtemp made it 0700
        if not exists:
            os.rename(self.staging, target)
            return
        if _exchange(self.staging, target):
            shutil.rmtree(self.staging, ignore_errors=True)      # now the old run
            return
        parent, name = os.path.split(target)
        old = os.path.join(parent, f".{name}{TAG}old-{self.id}")
        os.rename(target, old)
        try:
            os.rename(self.staging, target)
        except OSError:
            os.rename(old, target)
            raise
        shutil.rmtree(old, ignore_errors=True)

    def abort(self):
        shutil.rmtree(self.staging, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.abort()
            return False
        try:
            self.commit()
        except BaseException:
            self.abort()
            raise
        return False


def _umask() -> int:
    """The process umask, read without changing it (``os.umask`` would, for every thread)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o022
