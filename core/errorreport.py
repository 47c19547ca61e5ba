"""Error against run time (issue 5 §4, DESIGN §6).

For each estimator and a doubling series of samples per pixel, the wall time and the error of its
``dI/dp`` image against a reference:

* ``rmse``      √mean (est − ref)² over every pixel and channel;
* ``rel_rmse``  rmse / √mean ref² (``None`` when the reference is exactly zero);
* ``bias``      mean (est − ref), the mean signed error (``bias_stderr``: its standard error,
  std(est − ref)/√N, to judge whether it is more than noise).

References, best first (:class:`Reference`):

* ``exact`` — the analytic scenes of :mod:`core.analytic` (1-D quadrature of the tent along the
  projected edges): :func:`exact_reference`;
* ``fd`` — high-spp ``fd`` with common random numbers at two steps ``h₁ > h₂`` (usually ``h`` and
  ``h/2``): the finer step ``g(h₂)`` or the Richardson extrapolation
  ``(r² g(h₂) − g(h₁))/(r² − 1)``, ``r = h₁/h₂``, whichever has the smaller estimated error
  (:func:`fd_reference`).  ``|g(h₁) − g(h₂)|`` is reported (``step_difference``), split into noise
  (measured from two independent half batches) and truncation; the reference's own error estimate
  combines them.  fd's error is noise (∝ 1/√(h·spp) at moving edges) when edges move less than a
  pixel over ±h — Richardson would amplify it ~2× — and truncation when they move about a pixel or
  more (the default scene at fd_step 0.5) — Richardson removes most of it.

Sample counts: each row runs at its ``spp`` with the scene's ``sample_split`` (``"SPP"``: every
count at spp; ``"AUTO"``: the pilot of :mod:`core.samples` splits them wherever it costs at most
1/8 of the image samples — from 2 spp at 256×192, from 16 on small images — as a click on
*Compute* would); the row's ``samples`` says which counts made it (image, silhouettes, shadow
edges), so a ``TOTAL`` row's time and error are those of the split the user gets.

Timing: every estimator is run on its own, ``core.pipeline.compute(scene, estimators=(e,))``.
``seconds`` is that call's wall time less the stand-alone radiance render at ``p0`` when the
pipeline makes one apart from the estimator (the wall entry ``"radiance"``: ``fd`` does not need
it); estimators whose passes share their samples with the radiance (``interior``, ``pathwarp``)
pay for it, as they must.  ``seconds_with_radiance`` is the whole call.  The radiance pass alone
is timed per spp too (``Report.radiance``).  The reference uses another seed than the estimators
(independent noise).

Equal-error speed-up (:func:`equal_error_speedups`): for each row of an estimator, the time the
baseline (``fd``) needs for the same RMSE, by linear interpolation of log(seconds) against
log(error) along the baseline's series (its best error so far, so the curve is monotone), or, up
to a factor 2 in error outside its range, by the least-squares power law of the baseline (flagged
``extrapolated``; not at all when the baseline's error falls slower than seconds^-0.25).

:func:`write` puts ``error_report.csv``, ``error_report.json`` and ``error_report.png`` (log-log
error against seconds; matplotlib is optional and imported only there: without it there is no
plot and the JSON says so) into a folder, all or nothing (one whole run, :mod:`core.outdir`).
No bpy here.
"""
from __future__ import annotations

import csv
import io
import json
import math
import time
from dataclasses import dataclass, field

import numpy as np

from . import estimators as estimator_table
from . import pipeline, workers
from .fd import fd_gradient
from .report import clean, json_default
from .scene import FDStates, Scene, SceneError
from .streams import REFERENCE_SEED_OFFSET

ROW_KEYS = ("estimator", "spp", "seconds", "rmse", "rel_rmse", "bias")   # the panel's 6 columns
EXTRA_KEYS = ("seconds_with_radiance", "bias_stderr", "samples")
CSV_KEYS = ROW_KEYS + EXTRA_KEYS
FILES = {"csv": "error_report.csv", "json": "error_report.json", "png": "error_report.png"}
EXTRAPOLATE = 2.0        # equal-error times are extrapolated at most this factor in error beyond a series


@dataclass
class Reference:
    """The image the estimators are measured against.

    ``kind`` ``'exact'`` or ``'fd'``; ``image`` (H, W, 3) float64 ``dI/dp``; ``note`` says what it
    is; ``error_estimate`` its own error (RMS over the image; 0 for ``exact`` up to quadrature
    rounding); ``details`` the method, steps, spp, seed, seconds.
    """

    kind: str
    image: np.ndarray
    note: str
    error_estimate: float = 0.0
    details: dict = field(default_factory=dict)

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(np.square(self.image, dtype=np.float64))))

    def to_dict(self) -> dict:
        rms = self.rms
        return {"kind": self.kind, "note": self.note, "rms": rms,
                "error_estimate": float(self.error_estimate),
                "error_estimate_rel": (float(self.error_estimate) / rms) if rms > 0 else None,
                **self.details}


# ------------------------------------------------------------------------------- references
def exact_reference(analytic) -> Reference:
    """The exact ``dI/dp`` of an :class:`core.analytic.AnalyticScene`."""
    t0 = time.perf_counter()
    img = np.asarray(analytic.exact(), dtype=np.float64)
    return Reference("exact", img,
                     f"exact dI/dp of the analytic scene '{analytic.name}' ({analytic.what}) by 1-D "
                     "Gauss-Legendre quadrature of the tent filter along the projected edges",
                     0.0, {"method": "analytic", "scene": analytic.name,
                           "seconds": time.perf_counter() - t0})


def fd_reference(states_h: FDStates, states_h_half: FDStates, spp: int, seed: int, *, threads=None,
                 max_bounces: int = 0, method: str = "auto", cancel=None,
                 progress=None, parallel: str = "PROCESSES") -> Reference:
    """High-spp ``fd`` reference from two steps ``h₁ > h₂`` (``states_h``, ``states_h_half``).

    Each step is rendered as two independent half-spp batches (seeds ``seed`` and ``seed + 1``;
    common random numbers between the ± renders and between the steps within a batch), so the
    noise is measured, not guessed: ``noise(x) = RMS(x_a − x_b)/2`` for the mean of the batches.
    With ``d = fd(h₁) − fd(h₂)`` (``step_difference`` = RMS d, the brief's |fd(h) − fd(h/2)|), the
    truncation part ``T = √max(RMS² d − noise² d, 0)``; for ``fd(h) = g + c h²`` the finer step's
    bias is ``T/(r² − 1)``.  ``method``: ``'finer'`` (model error √(noise² + (T/(r²−1))²)),
    ``'richardson'`` ``(r² fd(h₂) − fd(h₁))/(r² − 1)`` (model error: its noise; O(h⁴) left), or
    ``'auto'`` (default): the one with the smaller model error.  ``error_estimate`` is the
    conservative ``step_difference``: the O(h²) model is optimistic once edges move a pixel or more
    over ±h (on the analytic scenes step_difference bounded the true error of either method in
    every case tried, h = 0.05 … 0.4, while the model errors were up to 80× too small)."""
    if method not in ("auto", "richardson", "finer"):
        raise SceneError(f"fd reference method must be 'auto', 'finer' or 'richardson', got {method!r}")
    if int(spp) != spp or spp < 2:
        raise SceneError(f"reference spp must be an integer >= 2 (two half batches), got {spp}")
    a, b = (states_h, states_h_half) if states_h.h > states_h_half.h else (states_h_half, states_h)
    if not a.h > b.h:
        raise SceneError(f"the fd reference needs two different steps, got h = {a.h} twice")
    progress = progress or (lambda f, m: None)
    t0 = time.perf_counter()
    half = int(spp) // 2
    g = {}
    for k, (st, bat) in enumerate(((a, 0), (b, 0), (a, 1), (b, 1))):
        progress(k / 4, f"fd reference, h = {st.h:g}, batch {bat + 1}/2")
        g[st.h, bat] = fd_gradient(st, spp=half, seed=seed + bat, threads=threads, cancel=cancel,
                                   max_bounces=max_bounces, parallel=parallel)
    progress(1.0, "fd reference done")

    def rms(x):
        return float(np.sqrt(np.mean(np.square(x))))
    g1, g2 = (g[a.h, 0] + g[a.h, 1]) / 2, (g[b.h, 0] + g[b.h, 1]) / 2
    r2 = (a.h / b.h) ** 2
    rich = (r2 * g2 - g1) / (r2 - 1.0)
    rich_a, rich_b = ((r2 * g[b.h, i] - g[a.h, i]) / (r2 - 1.0) for i in (0, 1))
    d = g1 - g2
    noise_d = rms((g[a.h, 0] - g[b.h, 0]) - (g[a.h, 1] - g[b.h, 1])) / 2
    step_diff = rms(d)
    trunc = math.sqrt(max(step_diff ** 2 - noise_d ** 2, 0.0))
    noise_fine = rms(g[b.h, 0] - g[b.h, 1]) / 2
    noise_rich = rms(rich_a - rich_b) / 2
    model_fine = math.sqrt(noise_fine ** 2 + (trunc / (r2 - 1.0)) ** 2)
    model_rich = noise_rich
    chosen = method if method != "auto" else ("richardson" if model_rich < model_fine else "finer")
    img = rich if chosen == "richardson" else g2
    how = (f"Richardson extrapolation (r²·fd(h₂) − fd(h₁))/(r² − 1), r = {a.h / b.h:g}"
           if chosen == "richardson" else f"the finer step h₂ = {b.h:g}")
    note = (f"high-sample fd ({2 * half} spp in two independent batches, seeds {seed} and {seed + 1}) "
            f"with common random numbers at two steps h₁ = {a.h:g} and h₂ = {b.h:g}: {how}"
            + (" (chosen by the smaller model error)" if method == "auto" else "")
            + f"; its own error is taken as RMS |fd(h₁) − fd(h₂)| = {step_diff:.3g} (truncation "
              f"{trunc:.3g}, noise {noise_d:.3g}; O(h²) model errors: finer {model_fine:.3g}, "
              f"Richardson {model_rich:.3g})")
    err = step_diff
    return Reference("fd", img, note, err,
                     {"method": chosen, "asked": method, "steps": [float(a.h), float(b.h)],
                      "spp": 2 * half, "seed": int(seed), "step_difference": step_diff,
                      "truncation_estimate": trunc, "noise_finer": noise_fine, "noise_richardson": noise_rich,
                      "model_error_finer": model_fine, "model_error_richardson": model_rich,
                      "seconds": time.perf_counter() - t0})


def analytic_of(scene: Scene):
    """The :class:`core.analytic.AnalyticScene` a scene was written from (``scene.info["analytic"]``,
    set by ``python -m core demo``), checked against the scene's own geometry; ``None`` if untagged."""
    tag = scene.info.get("analytic") if isinstance(scene.info, dict) else None
    if not tag:
        return None
    from .analytic import ANALYTIC_SCENES
    name = tag.get("name") if isinstance(tag, dict) else str(tag)
    if name not in ANALYTIC_SCENES:
        raise SceneError(f"info['analytic'] names '{name}', which is not one of {sorted(ANALYTIC_SCENES)}")
    a = ANALYTIC_SCENES[name]()
    s = a.at(a.p0)
    same = (s.camera.resolution_x == scene.camera.resolution_x
            and s.camera.resolution_y == scene.camera.resolution_y
            and np.allclose(s.camera.matrix_world, scene.camera.matrix_world)
            and len(s.meshes) == len(scene.meshes)
            and all(m.vertices.shape == n.vertices.shape and np.allclose(m.vertices, n.vertices)
                    and np.allclose(m.velocity, n.velocity) for m, n in zip(s.meshes, scene.meshes)))
    if not same:
        raise SceneError(f"info['analytic'] says '{name}' but the scene's camera or geometry differs "
                         "from it; the exact reference cannot be used (pass --reference fd)")
    return a


def two_fd_steps(scene: Scene):
    """``(states at h₁, states at h₂)``, the two smallest distinct steps of ``scene.fd_states``
    and ``scene.fd_extra``, or ``None`` when the scene has fewer than two."""
    allfd = ([scene.fd_states] if scene.fd_states is not None else []) + list(scene.fd_extra)
    hs = sorted({float(f.h) for f in allfd})
    if len(hs) < 2:
        return None
    pick = {float(f.h): f for f in reversed(allfd)}
    return pick[hs[1]], pick[hs[0]]


def auto_reference(scene: Scene, kind: str = "auto", *, spp: int = 256, seed: int = REFERENCE_SEED_OFFSET,
                   threads=None, max_bounces: int = 0, method: str = "auto", cancel=None,
                   progress=None, parallel: str = "PROCESSES") -> Reference:
    """The best reference the scene allows: ``exact`` when it is a tagged analytic scene, else
    ``fd`` at two steps; ``kind`` forces one ('exact' or 'fd').  Clear errors otherwise."""
    if kind not in ("auto", "exact", "fd"):
        raise SceneError(f"reference must be 'auto', 'exact' or 'fd', got {kind!r}")
    if kind in ("auto", "exact"):
        a = analytic_of(scene)
        if a is not None:
            if max_bounces:
                raise SceneError("the exact reference is for direct visibility (max_bounces = 0);"
                                 f" got max_bounces = {max_bounces}")
            return exact_reference(a)
        if kind == "exact":
            raise SceneError("reference 'exact' needs an analytic scene (one written by "
                             "`python -m core demo`, or --analytic NAME)")
    pair = two_fd_steps(scene)
    if pair is None:
        raise SceneError("no reference: the scene is not an analytic one and does not hold fd states at"
                         " two steps (Scene.fd_states at h and Scene.fd_extra at h/2; the Blender"
                         " operator and `python -m core demo` export both)")
    return fd_reference(pair[0], pair[1], spp, seed, threads=threads, max_bounces=max_bounces,
                        method=method, cancel=cancel, progress=progress, parallel=parallel)


# ------------------------------------------------------------------------------- metrics
def errors(estimate: np.ndarray, reference: np.ndarray) -> dict:
    """RMSE, relative RMSE, bias (mean signed error) and its standard error."""
    est = np.asarray(estimate, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    if est.shape != ref.shape:
        raise SceneError(f"estimate shape {est.shape} differs from the reference's {ref.shape}")
    err = est - ref
    rmse = float(np.sqrt(np.mean(err ** 2)))
    ref_rms = float(np.sqrt(np.mean(ref ** 2)))
    return {"rmse": rmse, "rel_rmse": rmse / ref_rms if ref_rms > 0 else None,
            "bias": float(np.mean(err)), "bias_stderr": float(np.std(err) / np.sqrt(err.size))}


def doubling(lo: int, hi: int) -> list:
    """``lo, 2lo, 4lo, …`` up to ``hi``."""
    if lo < 1 or hi < lo:
        raise SceneError(f"spp series: need 1 <= lowest <= highest, got {lo}, {hi}")
    out, s = [], int(lo)
    while s <= hi:
        out.append(s)
        s *= 2
    return out


def parse_spps(text) -> list:
    """``"4,8,16"`` → [4, 8, 16]; ``"4..64"`` → the doubling series 4, 8, …, 64."""
    if isinstance(text, (list, tuple)):
        vals = [int(v) for v in text]
    else:
        t = str(text).strip()
        if ".." in t:
            lo, hi = t.split("..", 1)
            return doubling(int(lo), int(hi))
        try:
            vals = [int(v) for v in t.split(",") if v.strip()]
        except ValueError:
            raise SceneError(f"spp series must be integers like 4,8,16 or 4..64, got {text!r}") from None
    if not vals or any(v < 1 for v in vals):
        raise SceneError(f"spp series must be positive integers, got {text!r}")
    return sorted(set(vals))


# ------------------------------------------------------------------------------- the report
@dataclass
class Report:
    rows: list                       # dicts with CSV_KEYS
    reference: Reference
    radiance: list = field(default_factory=list)      # {spp, seconds}: the radiance pass alone
    speedups: list = field(default_factory=list)      # equal_error_speedups(rows)
    summary: dict = field(default_factory=dict)       # estimator -> speed-up over the baseline
    notes: list = field(default_factory=list)
    settings: dict = field(default_factory=dict)
    seconds: float = 0.0

    def panel_rows(self) -> list:
        """Rows with the six panel columns only (``report["error_report"]["rows"]``)."""
        return [{k: r[k] for k in ROW_KEYS} for r in self.rows]

    def to_dict(self) -> dict:
        return {"rows": [dict(r) for r in self.rows], "reference": self.reference.to_dict(),
                "radiance": list(self.radiance), "speedups": list(self.speedups),
                "equal_error_speedup": dict(self.summary), "notes": list(self.notes),
                "settings": dict(self.settings), "seconds": float(self.seconds)}


def _own_seconds(result, wall_total: float) -> float:
    wall = result.report.get("seconds", {}).get("wall", {}) or {}
    return max(wall_total - float(wall.get("radiance", 0.0)), 0.0)


def _counts(result) -> str:
    """``"image/silhouettes/shadow edges"`` samples per pixel that made a row (its report's
    ``samples`` section)."""
    s = result.report.get("samples", {})
    return "/".join(str(s.get(k, "")) for k in ("image_spp", "primary_spp", "shadow_spp"))


def run(scene: Scene, estimators, spps, reference: Reference, *, seed: int = 0, threads=None,
        max_bounces: int = 0, progress=None, cancel=None, baseline: str = "FD",
        sample_split: str = "SPP", parallel: str = "PROCESSES") -> Report:
    """Run every estimator of ``estimators`` (each on its own) at every spp of ``spps`` and measure
    it against ``reference``.  ``spps``: a series for all, or ``{estimator: series}`` (key ``"*"``
    for the others), e.g. a longer series for FD so equal-error speed-ups interpolate.
    ``sample_split``: how each row's counts follow its spp (module docstring); ``threads`` and
    ``parallel`` (:attr:`core.settings.Settings.parallel`) as in every run's Settings.
    ``progress(fraction, message)``; ``cancel()`` → ``Cancelled``."""
    t_start = time.perf_counter()
    items_before = workers.items_so_far()
    progress = progress or (lambda f, m: None)
    per = {str(k).strip().upper(): parse_spps(v) for k, v in spps.items()} if isinstance(spps, dict) else None
    spps = sorted(set().union(*per.values())) if per else parse_spps(spps)
    est = []
    for e in estimators:
        e = str(e).strip().upper()
        if e and e not in est:
            est.append(e)
    pipeline.check_estimators(est)
    notes = []
    if not est:
        raise SceneError("no estimator asked; choose from " + ", ".join(estimator_table.NAMES))
    if "FD" in est and scene.fd_states is None:
        raise SceneError("estimator FD needs the scene states at p0 ± h (Scene.fd_states)")
    H, W = scene.camera.resolution_y, scene.camera.resolution_x
    if reference.image.shape != (H, W, 3):
        raise SceneError(f"reference image shape {reference.image.shape} does not match the scene's "
                         f"{(H, W, 3)}")
    if reference.kind == "fd" and seed in (reference.details.get("seed"), reference.details.get("seed", -9) + 1):
        notes.append("the fd reference uses the estimators' seed: their noise is not independent")
    def series_of(e):
        return per.get(e, per.get("*", [])) if per else spps
    weight = {e: estimator_table.get(e).cost for e in est}
    total = sum(weight[e] * s for e in est for s in series_of(e)) + sum(spps)
    done = 0.0
    rows, radiance = [], []
    for spp in spps:
        for e in [e for e in est if spp in series_of(e)]:
            w = weight[e] * spp
            base = done

            def sub(f, m, base=base, w=w, e=e, spp=spp):
                progress((base + f * w) / total, f"{e} at {spp} spp: {m}")
            sub(0.0, "start")
            t0 = time.perf_counter()
            res = pipeline.compute(scene, estimators=(e,), spp=spp, seed=seed, max_bounces=max_bounces,
                                   threads=threads, progress=sub, cancel=cancel, sample_split=sample_split,
                                   parallel=parallel)
            wall = time.perf_counter() - t0
            name = estimator_table.PASS_OF[e]
            if name not in res.passes:
                notes.append(f"estimator {e} gave no {name} pass at {spp} spp; left out")
                done += w
                continue
            m = errors(res.passes[name], reference.image)
            rows.append({"estimator": e, "spp": int(spp), "seconds": _own_seconds(res, wall),
                         "rmse": m["rmse"], "rel_rmse": m["rel_rmse"], "bias": m["bias"],
                         "seconds_with_radiance": wall, "bias_stderr": m["bias_stderr"],
                         "samples": _counts(res)})
            done += w
        progress(done / total, f"radiance alone at {spp} spp")
        t0 = time.perf_counter()
        pipeline.compute(scene, estimators=(), spp=spp, seed=seed, max_bounces=max_bounces,
                         threads=threads, cancel=cancel, parallel=parallel)
        radiance.append({"spp": int(spp), "seconds": time.perf_counter() - t0})
        done += spp
    progress(1.0, "error report done")
    rows.sort(key=lambda r: (est.index(r["estimator"]), r["spp"]))
    speed = equal_error_speedups(rows, baseline) if baseline in est else []
    summary = summarize_speedups(speed)
    if reference.kind == "fd" and "FD" in est:
        notes.append("FD is measured against an fd reference: FD's O(h²) truncation shows in its "
                     "error only as far as the reference removed it"
                     + (" (Richardson: most of it)" if reference.details.get("method") == "richardson"
                        else " (finer step: 3/4 of it for h/2)"))
    ref_rel = reference.to_dict()["error_estimate_rel"]
    if reference.kind == "fd" and ref_rel is not None and ref_rel > 0.2:
        notes.append(f"the fd reference is poor (own error ~{ref_rel:.0%} of its RMS): errors below that "
                     "level are not resolved; lower the reference step (edges should move well under a "
                     "pixel over ±h) and raise the reference spp")
    if any(r["rel_rmse"] is None for r in rows):
        notes.append("the reference is exactly zero: rel_rmse is undefined (null)")
    report = Report(rows, reference, radiance, speed, summary, notes,
                    {"estimators": est, "spps": {e: series_of(e) for e in est} if per else spps,
                     "sample_split": str(sample_split).upper(),
                     "seed": int(seed), "threads": threads, **workers.usage(str(parallel), items_before),
                     "max_bounces": int(max_bounces), "baseline": baseline,
                     "resolution": [int(W), int(H)], "p0": float(scene.p0),
                     "fd_step": None if scene.fd_states is None else float(scene.fd_states.h),
                     "implemented": list(estimator_table.NAMES)})
    report.seconds = time.perf_counter() - t_start
    return report


# ------------------------------------------------------------------------------- speed-ups
def _loglog_fit(t, e):
    """Least-squares ``log e = a + b log t``; ``None`` when undetermined or not decreasing."""
    t, e = np.asarray(t, float), np.asarray(e, float)
    ok = (t > 0) & (e > 0)
    if ok.sum() < 2 or np.ptp(np.log(t[ok])) == 0:
        return None
    b, a = np.polyfit(np.log(t[ok]), np.log(e[ok]), 1)
    return (a, b) if b < 0 else None


def seconds_at_error(series, error: float):
    """``(seconds, extrapolated)`` at which ``series`` (rows of one estimator) reaches ``error``
    (RMSE), interpolated in log-log along its best-so-far error; ``(None, None)`` if it cannot."""
    pts = sorted((r["seconds"], r["rmse"]) for r in series if r["seconds"] > 0 and r["rmse"] > 0)
    if not pts or not error > 0:
        return None, None
    t = np.array([p[0] for p in pts])
    e = np.minimum.accumulate(np.array([p[1] for p in pts]))   # best error reached by time t
    keep = np.concatenate([[True], np.diff(e) < 0])             # strictly decreasing for interp
    t, e = t[keep], e[keep]
    le = np.log(error)
    if len(t) >= 2 and e[-1] <= error <= e[0]:
        return float(np.exp(np.interp(le, np.log(e[::-1]), np.log(t[::-1])))), False
    if not (e[-1] / EXTRAPOLATE <= error <= e[0] * EXTRAPOLATE):
        return None, None                       # too far outside the series to say
    fit = _loglog_fit([p[0] for p in pts], [p[1] for p in pts])
    if fit is None or fit[1] > -0.25:           # the series hardly converges: no extrapolation
        return None, None
    a, b = fit
    return float(np.exp((le - a) / b)), True


def equal_error_speedups(rows, baseline: str = "FD") -> list:
    """For each row of every estimator but ``baseline``: the baseline's seconds for the same
    RMSE and the speed-up ``baseline_seconds / seconds``."""
    base = [r for r in rows if r["estimator"] == baseline]
    out = []
    for r in rows:
        if r["estimator"] == baseline or not r["seconds"] > 0:
            continue
        tb, extrap = seconds_at_error(base, r["rmse"])
        if tb is None:
            continue
        out.append({"estimator": r["estimator"], "baseline": baseline, "spp": r["spp"],
                    "rmse": r["rmse"], "seconds": r["seconds"], "baseline_seconds": tb,
                    "speedup": tb / r["seconds"], "extrapolated": bool(extrap)})
    return out


def summarize_speedups(speedups) -> dict:
    """Per estimator: geometric mean of its equal-error speed-ups (interpolated points only when
    there are any), with the number of points and whether they were extrapolated."""
    out = {}
    for e in dict.fromkeys(s["estimator"] for s in speedups):
        pts = [s for s in speedups if s["estimator"] == e]
        inter = [s for s in pts if not s["extrapolated"]]
        use = inter or pts
        out[e] = {"baseline": use[0]["baseline"],
                  "speedup": float(np.exp(np.mean(np.log([s["speedup"] for s in use])))),
                  "speedup_all_points": float(np.exp(np.mean(np.log([s["speedup"] for s in pts])))),
                  "points": len(use), "extrapolated": not inter,
                  "rmse_range": [min(s["rmse"] for s in use), max(s["rmse"] for s in use)]}
    return out


# ------------------------------------------------------------------------------- files
def _fmt(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def csv_text(report: Report) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_KEYS)
    for r in report.rows:
        w.writerow([_fmt(r.get(k)) for k in CSV_KEYS])
    return buf.getvalue()


def table_text(report: Report) -> str:
    """A plain-text (Markdown) table of the rows and the speed-ups, for logs and the README."""
    rel_ok = all(r["rel_rmse"] is not None for r in report.rows)
    lines = ["| estimator | spp | seconds | RMSE | rel. RMSE | bias (± s.e.) | samples (image/silhouettes/shadow edges) |",
             "|---|---:|---:|---:|---:|---:|---|"]
    for r in report.rows:
        lines.append(f"| {r['estimator']} | {r['spp']} | {r['seconds']:.3f} | {r['rmse']:.4g} | "
                     + (f"{r['rel_rmse']:.4f}" if rel_ok else "—")
                     + f" | {r['bias']:+.2e} (± {r['bias_stderr']:.1e}) | {r.get('samples', '')} |")
    for e, s in report.summary.items():
        lines.append(f"\nequal-error speed-up of {e} over {s['baseline']}: {s['speedup']:.3g}x "
                     f"({s['points']} points, RMSE {s['rmse_range'][0]:.3g}–{s['rmse_range'][1]:.3g}"
                     + (", extrapolated" if s["extrapolated"] else "") + ")")
    return "\n".join(lines)


def plot(report: Report, path: str, title: str = "") -> None:
    """Log-log error against seconds, one line per estimator (spp at each point).  Imports
    matplotlib (Agg); raises ImportError without it."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    rel = all(r["rel_rmse"] is not None for r in report.rows)
    key = "rel_rmse" if rel else "rmse"
    fig = Figure(figsize=(6.4, 4.6), dpi=110)
    ax = fig.add_subplot(1, 1, 1)
    for e in dict.fromkeys(r["estimator"] for r in report.rows):
        rs = sorted((r for r in report.rows if r["estimator"] == e), key=lambda r: r["spp"])
        xs = [max(r["seconds"], 1e-6) for r in rs]
        ys = [max(r[key], 1e-12) for r in rs]
        (line,) = ax.plot(xs, ys, "o-", label=e.lower())
        for x, y, r in zip(xs, ys, rs):
            ax.annotate(str(r["spp"]), (x, y), textcoords="offset points", xytext=(3, 3),
                        fontsize=7, color=line.get_color())
    ref = report.reference
    if ref.kind == "fd" and ref.error_estimate > 0:
        y = ref.error_estimate / ref.rms if rel and ref.rms > 0 else ref.error_estimate
        ax.axhline(y, color="grey", ls="--", lw=1, label="fd reference's estimated own error")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall seconds (per estimator)")
    ax.set_ylabel("relative RMSE" if rel else "RMSE")
    ax.set_title(title or f"error against time — reference: {ref.kind}", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, format="png")


def write(report: Report, out_dir: str, title: str = "") -> dict:
    """``error_report.csv``, ``.json`` and ``.png`` in ``out_dir``; returns ``{kind: path or None}``.

    One whole run (:class:`core.outdir.Run`): everything is written beside the folder and swapped
    in, so a failure leaves the folder as it was; the compute's files in the same folder are
    kept; ``error_report.json["run"]`` says which run.  Without matplotlib: no PNG (the three
    files always agree) and a note in the JSON."""
    from .outdir import Run
    if not out_dir:
        raise SceneError("the error report needs an output folder (output_dir is empty)")
    notes = list(report.notes)
    png = True
    with Run(out_dir, "error_report") as run:
        try:
            plot(report, run.path(FILES["png"]), title)
        except ImportError as e:
            png = False
            run.discard(FILES["png"])
            notes.append(f"matplotlib is not available ({e}): no plot written")
        doc = report.to_dict()
        doc["notes"] = notes
        doc["files"] = {k: (v if (k != "png" or png) else None) for k, v in FILES.items()}
        doc["plot"] = FILES["png"] if png else None
        with open(run.path(FILES["csv"]), "w", newline="") as f:
            f.write(csv_text(report))
        json_path = run.path(FILES["json"])
        doc["run"] = run.info()
        with open(json_path, "w") as f:
            json.dump(clean(doc), f, indent=1, default=json_default, allow_nan=False)
    report.notes = notes
    return {k: (run.final_path(v) if (k != "png" or png) else None) for k, v in FILES.items()}
