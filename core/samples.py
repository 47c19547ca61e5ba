"""How many samples each independent part of a run gets (issue 13 "Separate sample counts").

A run's gradient images are sums of independent Monte Carlo estimates with their own sample
counts (:class:`core.settings.Settings`):

* the image passes (radiance, ``grad_interior``, ``grad_pathwarp``, the motion passes): image
  samples per pixel, ``image_spp``;
* the primary silhouettes of ``grad_boundary``: edge samples per pixel of silhouette length in
  the image, ``primary_spp`` (DESIGN §8);
* its shadow edges: ``shadow_spp`` per pixel of shadow-edge length.

``fd`` always renders at ``spp``.  A count left unset (None) is ``spp`` under
``sample_split = "SPP"``; under ``"AUTO"`` a run that asks ``TOTAL`` (interior + boundary, the
sum whose error the split trades) has its unset counts chosen by a short pilot; a run without
``TOTAL`` but with ``BOUNDARY`` and no image gradient renders its radiance (a preview no asked
gradient depends on) at ``spp / 8``.

**The split.**  Part ``i`` at count ``n_i`` has variance ``σ_i²/n_i`` (summed over pixels) and
costs ``c_i n_i`` seconds, so the sum has ``V = Σ σ_i²/n_i`` at ``T = Σ c_i n_i``.  ``V·T`` — the
inverse of the efficiency, what an equal-time or equal-error comparison measures — is smallest
(Cauchy–Schwarz) for ``n_i ∝ σ_i / √c_i``, Mitsuba's ``sppc``/``sppp``/``sppi`` split chosen
from measurements.  The scale is the one whose variance equals every count at ``spp``,
``Σ σ_i²/spp``:

    n_i = spp · (σ_i/√c_i) · (Σ_j σ_j √c_j) / (Σ_j σ_j²),

so ``T / T_spp = (Σ σ_j √c_j)² / (Σ σ_j² · Σ c_j) ≤ 1`` — the same error, sooner (the issue
measured interior at 4 spp + boundary at 32 spp at the error of everything at 32 spp in 0.23 of
the time on the black square).  Counts are rounded to powers of two (a choice that does not flip
with timing noise; square-ish film strata) and clamped to ``[1, 4·spp]``.

**The pilot.**  Each part is rendered twice at ``p = max(1, spp // 16)`` with seeds independent
of the run's: ``σ_i² = p · Σ_pixels (a − b)² / 2`` (the pixel variances of one render, times its
count) and ``c_i`` the faster render's seconds over ``p`` (the first may build per-state
tables).  Of a boundary part only the seconds its samples take count in ``c_i``
(:func:`core.boundary.sampling_seconds`): not its set-up, nor the shadow edges the pilot did not
see in the image, which get one sample each at any count.  On a tiny scene the set-up is most of
a 1-spp render, on a dense one those edges are; the rest is a fixed cost, which moves no count
(the optimum above depends on ``c_i`` alone) but is in the predicted time.  The image part
samples only every ``k``-th row of the sample grid
(:class:`core.film.Film` ``rows``; ``k ≤ PILOT_ROW_STRIDE``, at least ``PILOT_MIN_SAMPLES``
samples) on a film of ``m − 2`` pixel rows for its ``m`` rows, whose pixels sum independent
cells' contributions as the image's do: ``σ²`` of the image is ``H / (m − 2)`` times the film's
and ``c`` ``(H + 2) / m`` times its seconds.  Rows spread over the whole image see what one
band would miss, in one work item rather than ``m``.  The pilot
costs ``2p / (k·spp)`` of the run's image samples and runs when that is at most
``PILOT_SHARE`` (1/8: at 256×192, ``k = 8``, from 2 spp; a 64×48 image, ``k = 1``, from 16).
Stratified parts converge faster than ``1/n`` (the edge samples as ``N^-1.13`` in RMSE), so a
1-spp pilot overstates their variance at ``n``: the split then leans towards them, on the safe
side of the error.  The pilot's seconds are measured, so the chosen counts can differ between
runs on a busy machine; the report records them (set them explicitly to reproduce a run).
"""
from __future__ import annotations

import time

import numpy as np

from .settings import Settings

#: the largest share of the run's image samples the pilot may cost, else every count is spp
#: (bench/bench_samples.py at 8 spp: two whole 1-spp renders, a quarter, and their fixed costs
#: lost 30–43 % where the interior term is the error, more than the split won elsewhere)
PILOT_SHARE = 1 / 8
#: the image pilot samples every k-th row of the grid, k at most this …
PILOT_ROW_STRIDE = 8
#: … and keeps at least this many samples (a work item's fixed cost, ≈ 0.5 ms, stays small)
PILOT_MIN_SAMPLES = 4096
#: pilot seeds are the run's plus this (independent of the run's samples)
PILOT_SEED_OFFSET = 7_777_777
#: the radiance-only preview of a BOUNDARY run under AUTO, as a fraction of spp
PREVIEW_FRACTION = 8
#: no count above this multiple of spp
MAX_FACTOR = 4


def _quiet(fraction, message):
    pass


def pow2(x: float, hi: int) -> int:
    """``x`` rounded to a power of two (in log scale), in ``[1, hi]``."""
    if not np.isfinite(x) or x <= 1:
        return 1
    return int(min(hi, 2 ** int(np.round(np.log2(x)))))


def split(spp: int, sigma2: dict, cost: dict) -> dict:
    """Counts ``{part: n_i}`` for per-sample variances ``sigma2`` and seconds per count ``cost``
    (the formula of the module docstring); parts with no variance get 1."""
    s = {k: float(np.sqrt(max(v, 0.0))) for k, v in sigma2.items()}
    c = {k: max(float(cost[k]), 1e-12) for k in sigma2}
    var = sum(v * v for v in s.values())
    if var <= 0:
        return {k: int(spp) for k in sigma2}
    scale = spp * sum(s[k] * np.sqrt(c[k]) for k in s) / var
    return {k: pow2(scale * s[k] / np.sqrt(c[k]), MAX_FACTOR * int(spp)) for k in s}


def predicted(spp: int, counts: dict, sigma2: dict, cost: dict, fixed: dict = None) -> dict:
    """Variance and seconds of ``counts`` relative to every count at ``spp`` (``fixed``: each
    part's seconds at any count)."""
    f = sum((fixed or {}).values())
    v_spp = sum(sigma2.values()) / spp
    t_spp = f + sum(cost.values()) * spp
    v = sum(sigma2[k] / counts[k] for k in sigma2)
    t = f + sum(cost[k] * counts[k] for k in sigma2)
    return {"variance_ratio": v / v_spp if v_spp > 0 else 1.0, "time_ratio": t / t_spp if t_spp > 0 else 1.0}


def pilot_rows(width: int, height: int, p: int) -> np.ndarray:
    """The sample grid's rows (:class:`core.film.Film` ``rows``) the image pilot renders at
    ``p`` spp: every ``k``-th of the ``H + 2``, ``k`` as large as :data:`PILOT_ROW_STRIDE` and
    :data:`PILOT_MIN_SAMPLES` allow, the first at ``k // 2``."""
    ew, eh = width + 2, height + 2
    k = int(np.clip(ew * eh * p // PILOT_MIN_SAMPLES, 1, min(PILOT_ROW_STRIDE, eh // 3)))
    return np.arange(k // 2, eh, k)


def row_shares(rows, height: int) -> tuple:
    """``(variance share, cost share)`` of an image render on the sample grid's ``rows`` (a film
    of ``len(rows) − 2`` pixel rows) against the whole ``height``-row image: ``(m − 2)/H`` of
    its summed pixel variance, ``m/(H + 2)`` of its samples."""
    m = len(rows)
    return (m - 2) / height, m / (height + 2)


def _pilot(state, settings: Settings, parts: dict, p: int, fixed: dict = None) -> tuple:
    """``(sigma2, cost)`` of each part of ``parts`` (name → ``(render(settings) → image,
    (variance share, cost share))``: the render's summed pixel variance and seconds are these
    fractions of the part's).  A render may return ``(image, seconds)``, the seconds of it that
    scale with the count: ``cost`` is then those per count, and the rest goes into ``fixed``
    (name → seconds), when given."""
    sigma2, cost = {}, {}
    for name, (render, (var_share, cost_share)) in parts.items():
        imgs, secs, scaled = [], [], []
        for k in range(2):
            st = settings.with_(seed=settings.seed + PILOT_SEED_OFFSET + k, spp=p, image_spp=p,
                                primary_spp=p, shadow_spp=p, progress=_quiet, cancel=settings.cancel)
            t0 = time.perf_counter()
            out = render(st)
            secs.append(time.perf_counter() - t0)
            out, s = out if isinstance(out, tuple) else (out, secs[-1])
            imgs.append(np.asarray(out, dtype=np.float64))
            scaled.append(min(s, secs[-1]))
            settings.check_cancel()
        sigma2[name] = p * float(np.sum((imgs[0] - imgs[1]) ** 2)) / 2.0 / var_share
        k = int(np.argmin(secs))         # the faster render (the first may build per-state tables)
        cost[name] = scaled[k] / p / cost_share
        if fixed is not None:
            fixed[name] = (secs[k] - scaled[k]) / cost_share
    return sigma2, cost


def resolve(state, settings: Settings, names, image_passes, moves) -> tuple:
    """``(settings, section)``: ``settings`` with every count set (``image_spp``,
    ``primary_spp``, ``shadow_spp``), and the report's ``samples`` section saying what was
    chosen and why.  ``names``: the asked estimators; ``image_passes``: what the image driver
    will render besides the radiance; ``moves``: :func:`core.scene.what_moves`."""
    spp = int(settings.spp)
    given = {"image": settings.image_spp, "primary": settings.primary_spp, "shadow": settings.shadow_spp}
    counts = {k: (spp if v is None else int(v)) for k, v in given.items()}
    section = {"split": settings.sample_split, "given": {f"{k}_spp": v for k, v in given.items()}}
    free = [k for k, v in given.items() if v is None]
    if settings.sample_split == "AUTO" and free:
        names = set(names)
        if "TOTAL" in names:
            if not any(bool(v) for v in moves.values()):
                section["why"] = "the parameter moves nothing (every gradient is 0): every count is spp"
            elif "image" in free and pilot_share(state, spp) > PILOT_SHARE:
                section["why"] = (f"spp {spp}: a pilot would cost {pilot_share(state, spp):.0%} of the run's"
                                  f" image samples (> {PILOT_SHARE:.0%}); every count is spp")
            else:
                counts, section = _auto_total(state, settings, image_passes, moves, counts, free, section)
        elif "BOUNDARY" in names and not image_passes and "image" in free:
            counts["image"] = max(1, spp // PREVIEW_FRACTION)
            section["why"] = (f"no asked gradient depends on the image samples (BOUNDARY without TOTAL):"
                              f" the radiance is a preview at spp/{PREVIEW_FRACTION}")
        else:
            section["why"] = "no TOTAL asked: the parts' errors are not summed, every unset count is spp"
    resolved = settings.with_(image_spp=counts["image"], primary_spp=counts["primary"], shadow_spp=counts["shadow"])
    section.update({"image_spp": counts["image"], "primary_spp": counts["primary"],
                    "shadow_spp": counts["shadow"], "fd_spp": spp})
    return resolved, section


def _pilot_count(spp: int) -> int:
    return max(1, int(spp) // 16)


def pilot_share(state, spp: int) -> float:
    """The image pilot's two renders as a share of the run's image samples at ``spp``."""
    cam, p = state.camera, _pilot_count(spp)
    rows = pilot_rows(cam.width, cam.height, p)
    return 2.0 * p * len(rows) / ((cam.height + 2) * spp)


def _auto_total(state, settings, image_passes, moves, counts, free, section):
    from . import boundary          # the boundary term's two parts, each at its own count
    from .passes import render_passes
    spp = int(settings.spp)
    p = _pilot_count(spp)
    parts = {}
    rows = pilot_rows(state.camera.width, state.camera.height, p)
    if "image" in free:
        wanted = tuple(image_passes) or ("radiance",)
        # the image samples carry the interior term and, with a bounce, the first bounce's
        # visibility (grad_boundary_bounce): the variance of their sum is what the split trades
        def image_part(st):
            imgs = render_passes(state, st, wanted, rows=rows)
            return sum(imgs[k] for k in ("grad_interior", "grad_boundary_bounce") if k in imgs)
        parts["image"] = (image_part, row_shares(rows, state.camera.height))
    def boundary_part(render):
        def part(st):
            stats = {}
            return render(state, st, stats), boundary.sampling_seconds(stats)
        return part, (1.0, 1.0)
    if "primary" in free and (moves["meshes"] or moves["camera"]):
        parts["primary"] = boundary_part(boundary.primary_boundary)
    if "shadow" in free:             # zero (so one sample) where no shadow edge moves
        parts["shadow"] = boundary_part(boundary.shadow_boundary)
    t0 = time.perf_counter()
    fixed = {}
    sigma2, cost = _pilot(state, settings, parts, p, fixed)
    chosen = split(spp, sigma2, cost) if parts else {}
    counts = dict(counts, **chosen)
    section["pilot"] = {"spp": p, "seconds": time.perf_counter() - t0,
                        "image_rows": [int(len(rows)), state.camera.height + 2],   # sampled, of the grid's
                        "sigma2": sigma2, "seconds_per_count": cost, "fixed_seconds": fixed,
                        **(predicted(spp, chosen, sigma2, cost, fixed) if parts else {})}
    section["reproduce"] = ("the pilot timed this machine, so two runs can choose different counts; set "
                            f"image_spp={counts['image']}, primary_spp={counts['primary']}, "
                            f"shadow_spp={counts['shadow']} (or sample_split='SPP') to repeat this run exactly")
    skipped = [k for k in free if k not in parts]
    section["why"] = ("pilot: counts ∝ σ/√c at the variance of every count at spp (minimum error × time)"
                      + (f"; {', '.join(skipped)} not run by this scene (spp)" if skipped else ""))
    return counts, section
