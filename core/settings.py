"""What a job is asked to do, in one value (instead of loose arguments through every signature).

:class:`Settings` holds the sample counts, the seed, the path depth, the thread count and how
work is spread over them (``parallel``: worker processes or threads, :mod:`core.workers`), the
work item size that bounds memory, and the two callbacks a long job needs (``progress`` and
``cancel``).  Every core entry point takes one; :meth:`Settings.checked` validates it and names
the bad field.

Sample counts (DESIGN §5, issue 13, :mod:`core.samples`): ``spp`` are the run's samples per
pixel (``fd`` renders at ``spp``); ``image_spp`` the image samples per pixel of the radiance and
every pass made from the same samples (interior, path warp, motion passes); the edge-sampled
boundary terms have their own densities, in samples per pixel of edge length in the image
(``primary_spp`` for primary silhouettes, ``shadow_spp`` for shadow edges).  ``None`` means "as
``spp``" under ``sample_split = "SPP"`` and "chosen by a pilot" under ``"AUTO"``
(:func:`core.samples.resolve`, which the pipeline calls before rendering).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Optional

from .errors import Cancelled, SceneError

#: default work item: at most this many image samples are in flight per thread (memory bound;
#: 16k keeps a work item's arrays in cache: 10–15 % faster than 64k, bench/bench_passes.py)
TILE_SAMPLES = 1 << 14
#: how unset sample counts are chosen (:mod:`core.samples`)
SAMPLE_SPLITS = ("SPP", "AUTO")
#: how work items are spread over ``threads`` cores: this process and ``threads − 1`` worker
#: processes (:mod:`core.workers`), or ``threads`` threads of this process
PARALLELS = ("PROCESSES", "THREADS")


def _no_progress(fraction: float, message: str) -> None:
    pass


@dataclass(frozen=True)
class Settings:
    spp: int = 16
    seed: int = 0
    max_bounces: int = 0
    threads: Optional[int] = None           # None = all cores
    image_spp: Optional[int] = None         # image samples per px of radiance + image passes (None = spp / auto)
    primary_spp: Optional[int] = None       # edge samples per px of primary silhouette (None = spp / auto)
    shadow_spp: Optional[int] = None        # edge samples per px of shadow edge (None = spp / auto)
    sample_split: str = "SPP"               # "SPP": unset counts are spp; "AUTO": chosen by a pilot
    tile_samples: int = TILE_SAMPLES        # image samples per work item: bounds peak memory
    parallel: str = "PROCESSES"             # "PROCESSES" or "THREADS" (core.workers)
    progress: Callable[[float, str], None] = field(default=_no_progress, compare=False, repr=False)
    cancel: Optional[Callable[[], bool]] = field(default=None, compare=False, repr=False)

    def checked(self) -> "Settings":
        """``self`` if every field is valid, else :class:`SceneError` naming the field."""
        def count(name, v, lo):
            if isinstance(v, bool) or int(v) != v or v < lo:
                kind = "a positive" if lo == 1 else "a non-negative"
                raise SceneError(f"{name} must be {kind} integer, got {v!r}")
        count("spp", self.spp, 1)
        count("seed", self.seed, 0)
        count("max_bounces", self.max_bounces, 0)
        count("tile_samples", self.tile_samples, 1)
        if self.parallel not in PARALLELS:
            raise SceneError(f"parallel must be one of {list(PARALLELS)}, got {self.parallel!r}")
        if self.sample_split not in SAMPLE_SPLITS:
            raise SceneError(f"sample_split must be one of {list(SAMPLE_SPLITS)}, got {self.sample_split!r}")
        for name in ("image_spp", "primary_spp", "shadow_spp"):
            if getattr(self, name) is not None:
                count(name, getattr(self, name), 1)
        if self.threads is not None:
            count("threads", self.threads, 1)
        return self

    @property
    def image(self) -> int:
        return self.spp if self.image_spp is None else self.image_spp

    @property
    def primary(self) -> int:
        return self.spp if self.primary_spp is None else self.primary_spp

    @property
    def shadow(self) -> int:
        return self.spp if self.shadow_spp is None else self.shadow_spp

    def with_(self, **changes) -> "Settings":
        return replace(self, **changes)

    def for_worker(self) -> "Settings":
        """The fields a work function uses, without the callbacks (they stay with the caller,
        which checks ``cancel`` between items and reports progress)."""
        return replace(self, progress=_no_progress, cancel=None, threads=1)

    def check_cancel(self) -> None:
        """Raise :class:`Cancelled` if the job was asked to stop."""
        if self.cancel is not None and self.cancel():
            raise Cancelled()


def settings_of(settings: Optional[Settings] = None, **kw) -> Settings:
    """A checked :class:`Settings` from an existing one and/or keyword fields (``progress=None``
    and ``cancel=None`` mean none)."""
    s = settings or Settings()
    kw = {k: v for k, v in kw.items() if not (k == "progress" and v is None)}
    return (replace(s, **kw) if kw else s).checked()
