"""Evaluation on the real crane capture: raw OBJ zip -> body -> model -> ``docs/results/crane.md``.

Run as ``.venv/bin/python bench/crane_report.py [--frames N] [--out docs/results]``. Steps:

1. read ``data/capture/crane_obj.zip`` (units and up axis from
   :func:`clothlayer.units.resolve_units_and_axis`, logged);
2. estimate the body under the clothing with :func:`clothlayer.estimation.estimate_body`
   (Anny ``anny:anny``), cached as an ``.npz`` outside the repository so that the report
   stage can be re-run; the cache keeps the measured estimation time;
3. train with 40 components and 20 % of the frames held out (Table 1 and Table 2 from the
   model's manifest);
4. the same numbers for a plain global PCA of the raw vertices (no body), with the same MLP
   regressing its coefficients from the same motion features;
5. per-vertex error renders (blue 0 mm -> red >= 50 mm) of a few frames, and timings.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import ESTIMATION_SOURCES, REPO, SHARED, option_setting, source_digest

from clothlayer.features import moving_average
from clothlayer.typed import FloatArray, IntArray

CRANE = SHARED / "data/capture/crane_obj.zip"
#: Paper values for Crane (Table 1: PCA error at 1, 5, 40, all components; Table 2).
PAPER_T1 = {"1": 26.53, "5": 14.87, "40": 3.08, "all": 0.11}
PAPER_T2 = {"E_train_mm": 4.71, "E_pred_mm": 4.28}


def log(line: str) -> None:
    """Print a timestamped progress line."""
    print(f"[{time.strftime('%H:%M:%S')}] {line}", flush=True)


def read_crane(frames: int | None) -> tuple[Any, str, float]:
    """The crane capture in the library frame, the units message and the read time (s)."""
    from clothlayer.formats import read_mesh_sequence
    from clothlayer.units import resolve_units_and_axis

    t0 = time.perf_counter()
    raw = read_mesh_sequence(CRANE, units="m", up_axis="z")  # as stored: no conversion
    units, up, message = resolve_units_and_axis(raw.vertices)
    log(f"units: {message}")
    seq = read_mesh_sequence(CRANE, units=units, up_axis=up)
    if frames is not None:
        seq = seq.with_vertices(seq.vertices[:frames])
    return seq, message, time.perf_counter() - t0


def estimate(clothing: Any, topology: str, options: Any, cache: Path) -> dict[str, Any]:
    """Estimate (or load from ``cache``) the body under ``clothing``."""
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.estimation import estimate_body

    if cache.exists():
        data = np.load(cache, allow_pickle=False)
        meta = json.loads(str(data["meta"]))
        if (meta["frames"] == clothing.n_frames and meta["options"] == repr(options)
                and meta.get("code") == source_digest(*ESTIMATION_SOURCES)):
            log(f"body: cached estimate {cache} ({meta['seconds']:.0f} s when measured)")
            return {"pose": data["pose"], "translation": data["translation"],
                    "vertices": data["vertices"], "outside_fraction": data["outside_fraction"],
                    "outside_max_mm": data["outside_max_mm"], "cached": str(cache), **meta}
    body = load_body_model(f"anny:{topology}")
    load_before = os.getloadavg()[0]
    est = estimate_body(clothing, body, options, progress=log)
    meta = {"frames": clothing.n_frames, "options": repr(options),
            "code": source_digest(*ESTIMATION_SOURCES), "seconds": est.seconds,
            "shape": est.body.shape, "yaw": est.yaw, "log": est.log, "topology": topology,
            "stage_seconds": {k: round(v, 1) for k, v in est.stage_seconds.items()},
            "load_average": [round(load_before, 2), round(os.getloadavg()[0], 2)]}
    assert est.body.pose is not None and est.body.translation is not None
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez(cache, pose=est.body.pose, translation=est.body.translation,
             vertices=est.vertices.astype(np.float32), outside_fraction=est.outside_fraction,
             outside_max_mm=est.outside_max_mm, meta=json.dumps(meta))
    return {"pose": est.body.pose, "translation": est.body.translation,
            "vertices": est.vertices, "outside_fraction": est.outside_fraction,
            "outside_max_mm": est.outside_max_mm, "cached": "", **meta}


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    from clothlayer.estimation import EstimationOptions

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=None, help="first N frames (default all)")
    ap.add_argument("--out", type=Path, default=REPO / "docs/results")
    ap.add_argument("--topology", default="anny")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache/clothlayer/crane_body.npz")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="an estimation option other than its default (the service's): "
                         "threads, init_iterations, track_iterations, refine_iterations, "
                         "margin, hand_weight or lowpass_frames, e.g. lowpass_frames=0 "
                         "(repeatable)")
    ap.add_argument("--estimate-only", action="store_true")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    clothing, units_message, read_s = read_crane(args.frames)
    log(f"read {clothing.n_frames} frames x {clothing.n_vertices} vertices in {read_s:.1f} s")
    # the service's protocol: EstimationOptions' defaults, as the ingest job runs them
    options = EstimationOptions()
    options = dataclasses.replace(options, **dict(option_setting(options, s) for s in args.set))
    est = estimate(clothing, args.topology, options, args.cache)
    if args.estimate_only:
        return 0
    report(args, clothing, units_message, read_s, est, options, t_start)
    return 0


def render(vertices: FloatArray, faces: IntArray, errors_mm: FloatArray, yaw: float,
           height_px: int = 480) -> Any:
    """Front view of a mesh coloured by per-vertex error, as a Pillow image.

    An orthographic splat: every triangle is sampled on a barycentric grid, the samples are
    drawn far to near (so the nearest wins each pixel), coloured by the mean error colour of
    the triangle (blue 0 mm -> red >= 50 mm) and shaded by the facing of its normal.

    Parameters
    ----------
    vertices : (n, 3) float
        Metres, Z-up.
    faces : (F, 3) int
    errors_mm : (n,) float
    yaw : float
        The body's yaw (radians about Z): the camera looks at the person's front.
    height_px : int
    """
    from PIL import Image

    from clothlayer.metrics import error_colors

    front = np.array([np.sin(yaw), -np.cos(yaw), 0.0])  # Anny faces -Y before the yaw
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(up, front)
    v = np.asarray(vertices, dtype=np.float64)
    sx, sy, depth = v @ right, v @ up, v @ front
    lo_y, hi_y = sy.min() - 0.03, sy.max() + 0.03
    scale = height_px / (hi_y - lo_y)
    width = int((sx.max() - sx.min() + 0.06) * scale) + 1
    px = (sx - sx.min() + 0.03) * scale
    py = (hi_y - sy) * scale
    tri = v[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    shade = 0.35 + 0.65 * np.abs(normal @ front)
    colour = error_colors(errors_mm[faces].mean(axis=1)) * shade[:, None]
    n_sub = 9
    a, b = np.meshgrid(np.arange(n_sub + 1), np.arange(n_sub + 1), indexing="ij")
    keep = a + b <= n_sub
    bary = np.stack([a[keep], b[keep], n_sub - a[keep] - b[keep]], 1) / n_sub  # (S, 3)
    sample_x = bary @ px[faces].T  # (S, F)
    sample_y = bary @ py[faces].T
    sample_d = bary @ depth[faces].T
    order = np.argsort(sample_d.ravel())  # far (small depth) first: the nearest is drawn last
    ix = np.clip(sample_x.ravel()[order].astype(int), 0, width - 1)
    iy = np.clip(sample_y.ravel()[order].astype(int), 0, height_px - 1)
    face_of = np.broadcast_to(np.arange(len(faces)), sample_x.shape).ravel()[order]
    image = np.full((height_px, width, 3), 255, dtype=np.uint8)
    image[iy, ix] = (colour[face_of] * 255).astype(np.uint8)
    return Image.fromarray(image)


def colour_bar(width: int, height: int = 40) -> Any:
    """The error colour ramp with its 0 and 50 mm labels."""
    from PIL import Image, ImageDraw

    from clothlayer.metrics import ERROR_COLOR_MAX_MM, error_colors

    ramp = error_colors(np.linspace(0, ERROR_COLOR_MAX_MM, width))
    image = np.full((height, width, 3), 255, dtype=np.uint8)
    image[:18] = (ramp[None] * 255).astype(np.uint8)
    bar = Image.fromarray(image)
    draw = ImageDraw.Draw(bar)
    draw.text((2, 22), "0 mm", fill=(0, 0, 0))
    draw.text((width - 60, 22), f">= {ERROR_COLOR_MAX_MM:.0f} mm", fill=(0, 0, 0))
    return bar


def panel(images: list[Any], labels: list[str]) -> Any:
    """Images side by side with a caption each and a colour bar below."""
    from PIL import Image, ImageDraw

    width = sum(im.width for im in images) + 10 * (len(images) - 1)
    height = max(im.height for im in images)
    out = Image.new("RGB", (width, height + 60), (255, 255, 255))
    draw = ImageDraw.Draw(out)
    x = 0
    for im, label in zip(images, labels, strict=True):
        out.paste(im, (x, 0))
        draw.text((x + 4, 4), label, fill=(0, 0, 0))
        x += im.width + 10
    out.paste(colour_bar(min(width, 400)), (0, height + 14))
    return out


def region(joint: str) -> str:
    """Body region of an Anny joint name (for the error breakdown)."""
    if joint.startswith(("upperarm", "lowerarm", "wrist", "finger", "metacarpal", "hand",
                         "clavicle", "shoulder", "thumb")):
        return "arms"
    if joint.startswith(("upperleg", "lowerleg", "foot", "toe", "pelvis.L", "pelvis.R")):
        return "legs"
    if joint.startswith(("neck", "head", "jaw", "eye", "tongue", "special", "oris", "temporalis",
                         "levator", "orbicularis", "risorius", "mandible", "nose", "ear")):
        return "head and neck"
    return "torso"


def fmt(x: float) -> str:
    """Millimetres with two decimals."""
    return f"{x:.2f}"


def compare(ours: float, paper: float) -> str:
    """``"3.00 mm against the paper's 3.08 (better)"``: a measured comparison in words."""
    word = "better" if ours < paper - 0.005 else "equal" if ours <= paper + 0.005 else "worse"
    return f"{fmt(ours)} mm against the paper's {fmt(paper)} ({word})"


def discussion(ours_t1: dict[str, float], raw_t1: dict[str, float], m: dict[str, Any],
               raw_t2: dict[str, float], variants: list[tuple[str, dict[str, Any]]],
               regions: list[tuple[str, float, float, float, float]], frac: FloatArray,
               jitter_body: float, jitter_cloth: float, heights: tuple[float, float],
               ) -> list[str]:
    """The report's discussion, every sentence derived from this run's measurements.

    Thresholds that turn a number into words: a variant "is not the cause" of an error when it
    changes it by less than 1 mm; the issue's bound on the body is 2 % of its vertices.
    """
    lines = ["## Discussion (generated from the measurements above)", ""]
    rows = [("Table 1, 1 component", ours_t1["1"], PAPER_T1["1"]),
            ("Table 1, 5 components", ours_t1["5"], PAPER_T1["5"]),
            ("Table 1, 40 components", ours_t1["40"], PAPER_T1["40"]),
            ("Table 1, all components", ours_t1["all"], PAPER_T1["all"]),
            ("E_train", m["E_train_mm"], PAPER_T2["E_train_mm"]),
            ("E_pred", m["E_pred_mm"], PAPER_T2["E_pred_mm"])]
    lines += ["**Against the paper.** " + "; ".join(
        f"{name}: {compare(ours, paper)}" for name, ours, paper in rows) + ".", ""]
    lines += [f"**What the offset layer buys.** With the same MLP and split, a global PCA of the"
              f" raw vertices predicts the held-out frames at {fmt(raw_t2['E_pred_mm'])} mm"
              f" against {fmt(m['E_pred_mm'])} mm for the offset layer"
              f" ({raw_t2['E_pred_mm'] / max(m['E_pred_mm'], 1e-9):.1f}x); at 1 and 5"
              f" components it needs {fmt(raw_t1['1'])} and {fmt(raw_t1['5'])} mm where the"
              f" offset layer needs {fmt(ours_t1['1'])} and {fmt(ours_t1['5'])}. At 40"
              f" components on the training frames the raw PCA is "
              + ("lower" if raw_t1["40"] < ours_t1["40"] else "not lower")
              + f" ({fmt(raw_t1['40'])} against {fmt(ours_t1['40'])} mm): one sequence's"
              f" {m['n_train_frames']} training frames span at most"
              f" {m['n_train_frames'] - 1} dimensions, which raw PCA fits without generalising.",
              ""]
    causes = []
    for label, mv in variants:
        pe = mv["pca_error_mm"]
        d1, d5 = pe["1"] - ours_t1["1"], pe["5"] - ours_t1["5"]
        dp = mv["E_pred_mm"] - m["E_pred_mm"]
        verdict = ("is not what sets the 1- and 5-component errors"
                   if max(abs(d1), abs(d5)) < 1.0 else "moves the 1- and 5-component errors")
        causes.append(f"*{label}* changes PCA-1 by {d1:+.2f} mm, PCA-5 by {d5:+.2f} mm and"
                      f" E_pred by {dp:+.2f} mm: it {verdict}")
    worst = max(regions, key=lambda r: r[2])
    legs = next((r for r in regions if r[0] == "legs"), None)
    region_text = (f"The region breakdown puts the largest 1-component error on the {worst[0]}"
                   f" ({fmt(worst[2])} mm, {100 * worst[1]:.0f} % of the vertices)"
                   + (f" against {fmt(legs[2])} mm on the legs" if legs and legs is not worst
                      else "") + ".")
    body_h, cloth_h = heights
    lines += ["**Where the error comes from (measured).** " + "; ".join(causes) + ". "
              + region_text
              + f" The fitted body is {body_h:.3f} m tall in a {cloth_h:.3f} m capture"
              f" (frame 0, vertical extents).", ""]
    bound = m["E_pca_test_mm"]
    lowpass_label, lowpass = next(((label, mv) for label, mv in variants
                                   if "low-passed" in label), ("", None))
    text = (f"**E_pred.** The subspace bound on the held-out frames is {fmt(bound)} mm, so the"
            f" regression adds {fmt(m['E_pred_mm'] - bound)} mm to reach {fmt(m['E_pred_mm'])}."
            f" Its inputs are the estimated body's joint angles and velocities; the body jitters"
            f" {'more' if jitter_body > jitter_cloth else 'less'} than the clothing"
            f" ({jitter_body:.2f} against {jitter_cloth:.2f} mm mean second difference)")
    if lowpass is not None:
        text += (f", and with the body's {lowpass_label.removeprefix('body ')} E_pred is"
                 f" {fmt(lowpass['E_pred_mm'])} mm")
    lines += [text + ".", ""]
    over = int((frac > 0.02).sum())
    lines += [f"**Body inside the clothing.** {100 * frac.mean():.2f} % of the non-hand body"
              f" vertices are more than 5 mm outside on average, worst frame"
              f" {100 * frac.max():.2f} %; {over} of {len(frac)} frames exceed the issue's 2 %"
              f" bound" + (" (met on every frame)." if over == 0 else "."), ""]
    return lines


def report(args: argparse.Namespace, clothing: Any, units_message: str, read_s: float,
           est: dict[str, Any], options: Any, t_start: float) -> None:
    """Train, evaluate, render and write ``crane.md``."""
    from clothlayer.body.anny_model import load_body_model
    from clothlayer.metrics import temporal_jitter_mm, vertex_errors_mm
    from clothlayer.regression import ClothingRegressor
    from clothlayer.sequence import BodySequence, Dataset, Sequence
    from clothlayer.subspace import OffsetPCA
    from clothlayer.training import (
        TrainingConfig,
        _truncate,
        model_inputs,
        split_frames,
        train_model,
    )

    n_t = clothing.n_frames
    model_name = f"anny:{est['topology']}"
    body_seq = BodySequence(shape=est["shape"], pose=est["pose"],
                            translation=est["translation"], model=model_name,
                            source=str(CRANE))
    dataset = Dataset((Sequence("crane", clothing, body_seq),), name="crane")
    config = TrainingConfig(n_components=40, test_fraction=0.2)
    t0 = time.perf_counter()
    model = train_model(dataset, config, progress=lambda st, f: log(f"train: {st} {f:.2f}"))
    train_s = time.perf_counter() - t0
    m = model.manifest["metrics"]
    log(f"trained in {train_s:.1f} s: E_train {m['E_train_mm']:.2f} mm, "
        f"E_pred {m['E_pred_mm']:.2f} mm, PCA {m['pca_error_mm']}")

    # per-vertex predictions of the offset-layer model, for every frame
    body = load_body_model(model_name)
    transforms = body.joint_transforms(est["shape"], est["pose"], est["translation"])
    rest = body.rest_vertices(est["shape"])
    layer = model.offset_layer()
    w_c = model.cloth_weights()
    x_all = model_inputs(model, est["pose"], est["translation"], clothing.fps, {})
    pred = layer.repose(model.pca.inverse_transform(model.regressor.predict(x_all))
                        .reshape(n_t, -1, 3), transforms, rest, cloth_weights=w_c)
    offsets = layer.extract(clothing.vertices, transforms, rest, cloth_weights=w_c)
    recon40 = layer.repose(model.pca.inverse_transform(model.pca.transform(
        offsets.reshape(n_t, -1))).reshape(n_t, -1, 3), transforms, rest, cloth_weights=w_c)
    test = split_frames(n_t, config.test_fraction, np.random.default_rng(config.seed))
    err_pred = vertex_errors_mm(pred, clothing.vertices)
    err_rec40 = vertex_errors_mm(recon40, clothing.vertices)

    # plain global PCA of the raw vertices, and the same MLP on its coefficients
    t0 = time.perf_counter()
    x_raw = clothing.vertices.reshape(n_t, -1)
    raw_full = OffsetPCA(n_components=None).fit(x_raw[~test])
    k_all = raw_full.n_components_
    k40 = min(40, k_all)  # fewer only for a short --frames run
    raw_curve = raw_full.error_curve(x_raw[~test], ks=[1, 5, k40, k_all])
    by_k = dict(zip(raw_curve["k"].tolist(), raw_curve["mean_error_mm"].tolist(), strict=True))
    raw_t1 = {"1": by_k[1], "5": by_k[5], "40": by_k[k40], "all": by_k[k_all]}
    raw40 = OffsetPCA.from_arrays(_truncate(raw_full, k40))
    reg = ClothingRegressor(tuple(config.hidden_units),
                            validation_fraction=config.validation_fraction,
                            max_iterations=config.max_iterations, random_state=config.seed)
    reg.fit(x_all[~test], raw40.transform(x_raw[~test]))
    raw_pred = raw40.inverse_transform(reg.predict(x_all)).reshape(n_t, -1, 3)
    err_raw = vertex_errors_mm(raw_pred, clothing.vertices)
    raw_s = time.perf_counter() - t0
    raw_t2 = {"E_train_mm": float(err_raw[~test].mean()), "E_pred_mm": float(err_raw[test].mean())}
    log(f"raw PCA: {raw_t1}, {raw_t2} in {raw_s:.1f} s")

    # diagnostics: the same training with one change each, to measure where error comes from
    variants: list[tuple[str, dict[str, Any]]] = []
    for label, cfg, pose, trans in (
        ("association to the nearest body vertex only (n_f = 1)",
         TrainingConfig(n_components=40, test_fraction=0.2, n_fuzzy=1),
         est["pose"], est["translation"]),
        ("body pose and translation low-passed over time (5-frame moving average"
         + (f", on top of the estimation's own {options.lowpass_frames}-frame one)"
            if options.lowpass_frames > 1 else ")"),
         config, moving_average(est["pose"], 5), moving_average(est["translation"], 5)),
        ("motion features low-passed over 5 frames (feature_smoothing = 5), body unchanged",
         TrainingConfig(n_components=40, test_fraction=0.2, feature_smoothing=5),
         est["pose"], est["translation"]),
    ):
        seq_v = Sequence("crane", clothing, BodySequence(
            shape=est["shape"], pose=pose, translation=trans, model=model_name))
        mv = train_model(Dataset((seq_v,), name="crane"), cfg).manifest["metrics"]
        variants.append((label, mv))
        log(f"variant {label}: E_train {mv['E_train_mm']:.2f}, E_pred {mv['E_pred_mm']:.2f},"
            f" PCA {mv['pca_error_mm']}")

    # where the 1-component error sits: clothing vertices grouped by their dominant bone
    sub1 = OffsetPCA.from_arrays(_truncate(model.pca, 1))
    recon1 = layer.repose(sub1.inverse_transform(sub1.transform(offsets.reshape(n_t, -1)))
                          .reshape(n_t, -1, 3), transforms, rest, cloth_weights=w_c)
    err1_v = vertex_errors_mm(recon1, clothing.vertices).mean(axis=0)
    err40_v = err_rec40.mean(axis=0)
    dominant = np.asarray(w_c.argmax(axis=1)).ravel()
    region_of = np.array([region(body.joint_names[j]) for j in dominant])
    regions = []
    for name in ("torso", "arms", "legs", "head and neck"):
        sel = region_of == name
        if sel.any():
            regions.append((name, float(sel.mean()), float(err1_v[sel].mean()),
                            float(err40_v[sel].mean()),
                            float(np.linalg.norm(offsets[:, sel], axis=-1).mean() * 1000)))

    # offset-layer Table 1 on every frame (the manifest's is on the training frames)
    t1 = {k: float(v) for k, v in m["pca_error_mm"].items()}
    k_model_all = max(int(k) for k in t1)
    ours_t1 = {"1": t1["1"], "5": t1["5"], "40": t1[str(min(40, k_model_all))],
               "all": t1[str(k_model_all)]}

    # diagnostics: where the error sits
    frac, worst = np.asarray(est["outside_fraction"]), np.asarray(est["outside_max_mm"])
    per_frame_pred = err_pred.mean(axis=1)
    per_frame_rec = err_rec40.mean(axis=1)
    corr_rec = float(np.corrcoef(frac, per_frame_rec)[0, 1])
    body_v = np.asarray(est["vertices"], dtype=np.float64)
    jitter_body = temporal_jitter_mm(body_v)
    jitter_cloth = temporal_jitter_mm(clothing.vertices)
    offset_norm = np.linalg.norm(offsets, axis=-1) * 1000
    knee = np.arange(17, min(23, n_t))

    # renders: held-out frames, one of them in the knee lift when held out
    out_dir = args.out / "crane"
    out_dir.mkdir(parents=True, exist_ok=True)
    held = np.flatnonzero(test)
    picks = list(held[np.linspace(0, len(held) - 1, 4).astype(int)]) if len(held) else [0]
    renders = []
    for k in picks:
        img = panel([render(clothing.vertices[k], clothing.faces, err_rec40[k], est["yaw"]),
                     render(clothing.vertices[k], clothing.faces, err_pred[k], est["yaw"]),
                     render(clothing.vertices[k], clothing.faces, err_raw[k], est["yaw"])],
                    ["offset PCA-40 recon", "offset MLP (held out)", "raw PCA MLP"])
        name = f"frame_{int(k):03d}.png"
        img.save(out_dir / name)
        renders.append((int(k), name))
    total_s = time.perf_counter() - t_start
    end_to_end = read_s + float(est["seconds"]) + train_s
    per_frame_est = float(est["seconds"]) / n_t

    lines = [
        "# Crane: the offset layer on a real capture",
        "",
        "Generated by `bench/crane_report.py` on "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
        f" from `data/capture/crane_obj.zip` ({n_t} frames x {clothing.n_vertices} vertices),"
        " 2-core shared machine. Every number below was measured in that run.",
        "",
        f"- Units and axes: {units_message} (converted Y-up -> Z-up by (x, y, z) -> (x, -z, y)).",
        f"- Body: Anny `{model_name}` ({body.n_vertices} vertices) estimated with"
        f" `estimate_body`, `{options!r}`.",
        f"- Fitted yaw {np.degrees(est['yaw']):.1f} deg; phenotypes "
        + ", ".join(f"{k} {v:.2f}" for k, v in est["shape"].items()) + ".",
        f"- Training: 40 components, 20 % of the frames held out at random (seed 0):"
        f" {m['n_train_frames']} training, {m['n_test_frames']} held-out frames.",
        "",
        "## Table 1: PCA reconstruction, mean vertex error (mm)",
        "",
        "Posed space, on the training frames (as the paper measures it).",
        "",
        "| components | paper (Crane) | ours: offset layer | raw-vertex global PCA |",
        "|---|---|---|---|",
    ]
    for k in ("1", "5", "40", "all"):
        label = f"all ({k_model_all})" if k == "all" else k
        lines.append(f"| {label} | {fmt(PAPER_T1[k])} | {fmt(ours_t1[k])} | {fmt(raw_t1[k])} |")
    lines += [
        "",
        "## Table 2: regression from motion parameters, 40 components (mm)",
        "",
        "| | paper (Crane) | ours: offset layer | raw-vertex PCA + same MLP |",
        "|---|---|---|---|",
        f"| E_train | {fmt(PAPER_T2['E_train_mm'])} | {fmt(m['E_train_mm'])} |"
        f" {fmt(raw_t2['E_train_mm'])} |",
        f"| E_pred (held out) | {fmt(PAPER_T2['E_pred_mm'])} | {fmt(m['E_pred_mm'])} |"
        f" {fmt(raw_t2['E_pred_mm'])} |",
        "",
        f"Subspace bound on the held-out frames (PCA-40 of their true offsets, no regression):"
        f" {fmt(m['E_pca_test_mm'])} mm. MLP iterations: {m['regression_iterations']}.",
        "",
        "## Body under the clothing",
        "",
        f"- Non-hand body vertices more than 5 mm outside the clothing (along the nearest"
        f" clothing vertex's normal, unless the clothing encloses them by its winding number:"
        f" `estimation.outside_report`): {100 * frac.mean():.2f} %"
        f" on average, worst frame {int(frac.argmax())} at {100 * frac.max():.2f} %;"
        f" frames over 2 %: {int((frac > 0.02).sum())} of {n_t}.",
        f"- Knee lift (frames {knee[0]}-{knee[-1]}): outside "
        + ", ".join(f"{100 * frac[k]:.1f} %" for k in knee) + ".",
        f"- Furthest poke-out: {worst.max():.1f} mm (median frame {np.median(worst):.1f} mm).",
        f"- Temporal jitter (mean second difference): body {jitter_body:.2f} mm,"
        f" clothing {jitter_cloth:.2f} mm.",
        f"- Offsets (clothing vertex to its associated body point): mean"
        f" {offset_norm.mean():.1f} mm, 95th percentile {np.percentile(offset_norm, 95):.1f} mm.",
        "",
        "## Timings",
        "",
        "| step | seconds |",
        "|---|---|",
        f"| read the zip (175 OBJ) | {read_s:.1f} |",
        f"| body estimation, whole sequence | {est['seconds']:.0f} |",
        f"| body estimation per frame ({clothing.n_vertices} clothing vertices,"
        f" {body.n_vertices} body vertices) | {per_frame_est:.2f} |",
        *(f"| &nbsp;&nbsp;estimation stage: {stage} | {sec:.1f} |"
          for stage, sec in est.get("stage_seconds", {}).items()),
        f"| training (association, offsets, PCA, MLP, evaluation) | {train_s:.1f} |",
        f"| end to end, raw zip to trained model | {end_to_end:.0f} |",
        f"| raw-vertex PCA + MLP comparison | {raw_s:.1f} |",
        f"| whole script (read, estimation, training, comparisons, renders) | {total_s:.0f} |",
        "",
        "Machine load (1-minute load average on 2 cores) around the body estimation: "
        + (" -> ".join(f"{x:.1f}" for x in est["load_average"]) if "load_average" in est
           else "not recorded by the run that measured it")
        + f"; at the end of this script: {os.getloadavg()[0]:.1f}. Seconds scale with it.",
        "",
        "Body estimation "
        + (f"loaded from the cache `{est['cached']}` written by an earlier run of this script with"
           " the same options; its time is the one measured in that run."
           if est["cached"] else "run in this invocation."),
        "",
        "Estimation log:",
        "",
        "```",
        *est["log"],
        "```",
        "",
        "## Per-vertex error renders",
        "",
        "Held-out frames, seen from the frame-0 front (the actor turns during the sequence)."
        " Left: offset-layer PCA-40 reconstruction; middle: the"
        " offset-layer model predicted from motion (E_pred); right: raw-vertex PCA-40 with the"
        " same MLP. Blue 0 mm -> red >= 50 mm.",
        "",
    ]
    for k, name in renders:
        lines += [f"Frame {k}: recon {per_frame_rec[k]:.1f} mm, predicted"
                  f" {per_frame_pred[k]:.1f} mm, raw {err_raw[k].mean():.1f} mm,"
                  f" body outside {100 * frac[k]:.2f} %", "",
                  f"![frame {k}](crane/{name})", ""]
    lines += ["## Diagnostics", "",
              "The same training with one change each (same split, same seed), mm:", "",
              "| variant | PCA 1 | PCA 5 | PCA 40 | E_train | E_pred |",
              "|---|---|---|---|---|---|",
              f"| as reported above | {fmt(ours_t1['1'])} | {fmt(ours_t1['5'])} |"
              f" {fmt(ours_t1['40'])} | {fmt(m['E_train_mm'])} | {fmt(m['E_pred_mm'])} |"]
    for label, mv in variants:
        pe = mv["pca_error_mm"]
        lines.append(f"| {label} | {fmt(pe['1'])} | {fmt(pe['5'])} | {fmt(pe['40'])} |"
                     f" {fmt(mv['E_train_mm'])} | {fmt(mv['E_pred_mm'])} |")
    lines += ["",
              "Offset-layer PCA error by body region (all frames; clothing vertices grouped by"
              " their dominant transferred skinning bone):", "",
              "| region | share of vertices | PCA 1 | PCA 40 | mean offset |",
              "|---|---|---|---|---|",
              *[f"| {n} | {100 * sh:.0f} % | {fmt(e1)} | {fmt(e40)} | {off:.0f} |"
                for n, sh, e1, e40, off in regions], "",
              f"- Correlation over frames between the body's outside fraction and the offset"
              f" PCA-40 reconstruction error: {corr_rec:.2f}.",
              f"- Offset PCA-40 reconstruction error per frame: median"
              f" {np.median(per_frame_rec):.2f} mm, worst frame {int(per_frame_rec.argmax())}"
              f" {per_frame_rec.max():.2f} mm.",
              f"- Offset-layer prediction error per held-out frame: median"
              f" {np.median(per_frame_pred[test]):.2f} mm, worst"
              f" {per_frame_pred[test].max():.2f} mm.",
              ""]
    heights = (float(np.ptp(body_v[0, :, 2])), float(np.ptp(clothing.vertices[0, :, 2])))
    lines += discussion(ours_t1, raw_t1, m, raw_t2, variants, regions, frac, jitter_body,
                        jitter_cloth, heights)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "crane.md").write_text("\n".join(lines) + "\n")
    (out_dir / "metrics.json").write_text(json.dumps({
        "table1_offset": ours_t1, "table1_raw": raw_t1, "table2_offset": {
            "E_train_mm": m["E_train_mm"], "E_pred_mm": m["E_pred_mm"]},
        "table2_raw": raw_t2, "estimation_seconds": est["seconds"], "train_seconds": train_s,
        "end_to_end_seconds": end_to_end, "outside_fraction": frac.tolist(),
        "per_frame_recon40_mm": per_frame_rec.tolist(),
        "per_frame_pred_mm": per_frame_pred.tolist()}, indent=1))
    log(f"wrote {args.out / 'crane.md'} in {total_s:.0f} s")


if __name__ == "__main__":
    raise SystemExit(main())
