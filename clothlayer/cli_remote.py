"""``clothlayer remote upload|train|synthesize|download``: a server's API from the command line.

Each verb is one call of :class:`clothlayer.client.Client`; ``--url`` and ``--key`` default to
``$CLOTHLAYER_URL`` and ``$CLOTHLAYER_KEY``. What a verb made is printed as JSON on stdout (ids
to pass to the next verb); progress bars go to stderr. Errors are one line on stderr with the
API's error code and detail, exit status 2. httpx and tuspy are imported when a verb runs, so
``clothlayer --help`` and the local commands never load them.

Example::

    export CLOTHLAYER_URL=http://127.0.0.1:8000 CLOTHLAYER_KEY=cl_...
    clothlayer remote upload demo-out/dataset --dataset skirts      # a bundle folder
    clothlayer remote train skirt --dataset <dataset id> --components 40
    clothlayer remote synthesize skirt --walk speed=1.3 --shape height=0.7 --out walk.glb
    clothlayer remote download <result id> --out walk.usdc
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: Suffixes ``--out`` may end in, and the download format each means.
OUT_FORMATS = {".npz": "npz", ".zip": "zip", ".pc2": "pc2", ".glb": "glb", ".usdc": "usdc",
               ".usd": "usd"}


def add_remote_commands(subparsers: Any) -> None:
    """Register ``remote`` and its verbs on the ``clothlayer`` argparse CLI."""
    remote = subparsers.add_parser(
        "remote", help="a clothlayer server's API: upload, train, synthesize, download",
        description="Call a clothlayer server (clothlayer serve, or production) over HTTP.")
    verbs = remote.add_subparsers(dest="verb", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--url", default=None,
                        help="the server, e.g. http://127.0.0.1:8000 (default $CLOTHLAYER_URL)")
    common.add_argument("--key", default=None, help="an API key (default $CLOTHLAYER_KEY)")
    common.add_argument("--quiet", action="store_true", help="no progress bars")
    common.add_argument("--timeout", type=float, default=None,
                        help="seconds to wait for a job (default: until it finishes)")

    up = verbs.add_parser(
        "upload", parents=[common], help="upload a file or folder (resumable), optionally into "
        "a dataset",
        description="Upload a file, or a folder as <folder>.zip, with tus; an interrupted "
        "upload of the same file resumes where the server stopped. With --dataset or "
        "--dataset-id the upload is ingested: a bundle (a folder or zip holding dataset.json) "
        "as a whole, anything else as one sequence (with --body).")
    up.add_argument("path", type=Path, help="file or folder to upload")
    up.add_argument("--filename", help="the name the server gets; its suffix is the format "
                    "(default: the file's, <folder>.zip for a folder)")
    up.add_argument("--chunk-size", type=float, default=16.0, help="MiB per request (16)")
    up.add_argument("--no-resume", action="store_true",
                    help="start a new upload even if an earlier one was interrupted")
    into = up.add_mutually_exclusive_group()
    into.add_argument("--dataset", metavar="NAME", help="create a dataset of this name and "
                      "ingest the upload into it")
    into.add_argument("--dataset-id", help="ingest the upload into this existing dataset")
    up.add_argument("--body", type=Path, help="the sequence's body (.npz, "
                    "docs/dataset-format.md); without it a sequence's body is estimated")
    up.add_argument("--name", help="sequence name (default: the file's stem)")
    up.add_argument("--fps", type=float, default=None, help="the sequence's frame rate")
    up.add_argument("--units", default="auto", choices=["auto", "m", "cm", "mm"])
    up.add_argument("--up-axis", default="auto", choices=["auto", "y", "z"])
    up.add_argument("--param", nargs="*", metavar="NAME=VALUE",
                    help="the sequence's semantic parameters, e.g. fit=1.1 material=0.1,0.3")
    up.set_defaults(func=functools.partial(run, upload_command))

    train = verbs.add_parser("train", parents=[common], help="train a new version of a model")
    train.add_argument("model", help="model name (created by its first version)")
    train.add_argument("--dataset", required=True, metavar="ID", help="dataset id")
    train.add_argument("--components", type=int, default=None, help="PCA components")
    train.add_argument("--config", type=Path, help="JSON file of training options")
    train.add_argument("--alias", help="point this alias (e.g. production) at the new version")
    train.add_argument("--no-wait", action="store_true", help="print the job and return")
    train.set_defaults(func=functools.partial(run, train_command))

    synth = verbs.add_parser("synthesize", parents=[common],
                             help="synthesize a sequence on the server, optionally download it")
    synth.add_argument("model", help="model name")
    synth.add_argument("--version", default="latest", help="version number or alias (latest)")
    motion = synth.add_mutually_exclusive_group()
    motion.add_argument("--walk", nargs="*", metavar="NAME=VALUE",
                        help="procedural walk options (speed=1.2 cadence=0.9 ...); the default "
                        "motion")
    motion.add_argument("--sequence", metavar="ID", help="the body motion of a stored sequence")
    motion.add_argument("--bvh", type=Path, help="a BVH clip (uploaded, then retargeted)")
    motion.add_argument("--motion", type=Path, help="body .npz with pose and translation")
    synth.add_argument("--frames", type=int, default=60, help="frames of a walk (60)")
    synth.add_argument("--fps", type=float, default=None,
                       help="output frame rate (default: the model's)")
    synth.add_argument("--shape", nargs="*", metavar="NAME=VALUE",
                       help="Anny phenotypes, e.g. height=0.7 weight=0.4")
    synth.add_argument("--param", nargs="*", metavar="NAME=VALUE",
                       help="semantic parameters, e.g. fit=1.1 material=0.1,0.3")
    synth.add_argument("--with-body", action="store_true", help="also return the body")
    synth.add_argument("--extrapolation", choices=["bounded", "free"], default="bounded")
    synth.add_argument("--keep-collisions", action="store_true",
                       help="leave garment vertices inside the body")
    synth.add_argument("--out", type=Path,
                       help="download the result here; the format follows the suffix: "
                       + ", ".join(OUT_FORMATS))
    synth.set_defaults(func=functools.partial(run, synthesize_command))

    down = verbs.add_parser("download", parents=[common], help="download a result")
    down.add_argument("result", help="result id")
    down.add_argument("--format", choices=sorted(set(OUT_FORMATS.values())),
                      help="default: from --out's suffix")
    down.add_argument("--out", type=Path, default=None,
                      help="file or folder (default: the current folder)")
    down.set_defaults(func=functools.partial(run, download_command))


def _client(args: argparse.Namespace) -> Any:
    from clothlayer.client import Client

    url = args.url or os.environ.get("CLOTHLAYER_URL")
    key = args.key or os.environ.get("CLOTHLAYER_KEY")
    if not url:
        raise _usage("no server: give --url or set CLOTHLAYER_URL")
    if not key:
        raise _usage("no API key: give --key or set CLOTHLAYER_KEY")
    return Client(url, key, progress=not args.quiet)


def _usage(message: str) -> Exception:
    from clothlayer.client import ClothlayerClientError

    return ClothlayerClientError(message)


def _print(value: Any) -> None:
    print(json.dumps(value, indent=2, default=str))


def _is_bundle(path: Path) -> bool:
    """Whether ``path`` is a dataset bundle: a folder or zip with ``dataset.json`` at its root."""
    if path.is_dir():
        return (path / "dataset.json").is_file()
    if path.suffix.lower() == ".zip" and zipfile.is_zipfile(path):
        with zipfile.ZipFile(path) as zf:
            return "dataset.json" in zf.namelist()
    return False


def upload_command(args: argparse.Namespace) -> int:
    """Upload, and with ``--dataset``/``--dataset-id`` ingest."""
    from clothlayer.cli import _parse_assignments

    parameters = _parse_assignments(args.param, "param")
    chunk = max(int(args.chunk_size * 1024 * 1024), 1)
    with _client(args) as client:
        done = client.upload_file(args.path, filename=args.filename, chunk_size=chunk,
                                  resume=not args.no_resume)
        out: dict[str, Any] = {"upload_id": done.id, "filename": done.filename,
                               "size": done.size, "resumed_from": done.resumed_from}
        if args.dataset is None and args.dataset_id is None:
            if args.body is not None:
                out["body_upload_id"] = client.upload(args.body, resume=not args.no_resume)
            _print(out)
            return 0
        dataset_id = args.dataset_id or client.create_dataset(args.dataset)["id"]
        if _is_bundle(args.path):
            if args.body is not None or args.name or parameters:
                raise _usage(f"{args.path} is a dataset bundle (it holds dataset.json): its "
                             "manifest names bodies, sequence names and parameters, so "
                             "--body, --name and --param do not apply")
            answer = client.add_bundle(dataset_id, done.id, timeout=args.timeout)
        else:
            sequence: dict[str, Any] = {
                "name": args.name or _stem(done.filename), "clothing_upload_id": done.id,
                "units": args.units, "up_axis": args.up_axis, "parameters": parameters}
            if args.fps is not None:
                sequence["fps"] = args.fps
            if args.body is not None:
                sequence["body_upload_id"] = out["body_upload_id"] = client.upload(
                    args.body, resume=not args.no_resume)
            answer = client.add_sequences(dataset_id, [sequence], timeout=args.timeout)
        dataset = answer["dataset"]
        out.update(job=answer["job"]["id"], dataset={
            "id": dataset["id"], "name": dataset["name"],
            "sequences": [s["name"] for s in dataset["sequences"]],
            "content_hash": dataset["content_hash"]})
        _print(out)
    return 0


def _stem(filename: str) -> str:
    name = filename
    for suffix in (".tar.gz", ".tgz"):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return Path(name).stem


def train_command(args: argparse.Namespace) -> int:
    """Train a version; print its number and metrics."""
    config: dict[str, Any] = {}
    if args.config is not None:
        try:
            config = json.loads(args.config.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise _usage(f"--config {args.config}: not a readable JSON file ({exc})") from exc
        if not isinstance(config, dict):
            raise _usage(f"--config {args.config}: expected a JSON object of training options")
    if args.components is not None:
        config["n_components"] = args.components
    with _client(args) as client:
        if args.no_wait:
            job = client.train(args.model, args.dataset, config, wait=False)
            _print({"job": job["id"], "state": job["state"]})
            return 0
        version = client.train(args.model, args.dataset, config, timeout=args.timeout)
        if args.alias:
            client.set_alias(args.model, args.alias, version["number"])
        _print({"model": args.model, "version": version["number"], "job": version["job_id"],
                "aliases": [*version["aliases"], *([args.alias] if args.alias else [])],
                "metrics": version["manifest"].get("metrics", {})})
    return 0


def _motion(args: argparse.Namespace, client: Any) -> dict[str, Any]:
    from clothlayer.cli import _parse_assignments

    motion: dict[str, Any]
    if args.sequence:
        motion = {"sequence_id": args.sequence}
    elif args.bvh is not None:
        motion = {"bvh_upload_id": client.upload(args.bvh)}
    elif args.motion is not None:
        from clothlayer.formats import read_body

        body = read_body(args.motion)
        if body.pose is None or body.translation is None:
            raise _usage(f"--motion {args.motion}: the body file has no pose and translation")
        motion = {"arrays": {"pose": body.pose.tolist(),
                             "translation": body.translation.tolist()}}
    else:
        motion = {"walk": {"frames": args.frames, **_parse_assignments(args.walk, "walk")}}
    if args.fps is not None:
        motion["fps"] = args.fps
    return motion


def synthesize_command(args: argparse.Namespace) -> int:
    """Synthesize; print the result, and with ``--out`` download it."""
    from clothlayer.cli import _parse_assignments

    fmt = _out_format(args.out) if args.out is not None else None
    with _client(args) as client:
        result = client.synthesize(
            args.model, args.version, _motion(args, client),
            shape=_parse_assignments(args.shape, "shape"),
            parameters=_parse_assignments(args.param, "param"), include_body=args.with_body,
            extrapolation=args.extrapolation, resolve_collisions=not args.keep_collisions,
            timeout=args.timeout)
        for warning in result.get("warnings", []):
            print(f"warning: {warning}", file=sys.stderr)
        out = {"result": result["id"], "model": result["model"], "version": result["version"],
               "frames": result["n_frames"], "warnings": result["warnings"],
               "quality": result.get("quality")}
        if args.out is not None and fmt is not None:
            out["out"] = str(client.download(result["id"], fmt, args.out))
        _print(out)
    return 0


def _out_format(out: Path) -> str:
    fmt = OUT_FORMATS.get(out.suffix.lower())
    if fmt is None:
        raise _usage(f"--out {out}: cannot tell the format from the suffix "
                     f"{out.suffix or '(none)'!r}; use one of {', '.join(OUT_FORMATS)}")
    return fmt


def download_command(args: argparse.Namespace) -> int:
    """Download a result; print the file written."""
    if args.format is None and (args.out is None or args.out.is_dir()):
        raise _usage("give --format, or --out with a file name whose suffix is the format")
    fmt = args.format or _out_format(args.out)
    with _client(args) as client:
        _print({"out": str(client.download(args.result, fmt, args.out))})
    return 0


def run(func: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    """Run a verb; the client's errors become one line on stderr and exit status 2."""
    from clothlayer.client import ClothlayerClientError

    try:
        return func(args)
    except ClothlayerClientError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # what was sent stays on the server: an upload resumes, a job goes on running
        print("interrupted: run the same upload again to resume it; a job goes on running on "
              "the server (GET /v1/jobs/<id>)", file=sys.stderr)
        return 130
