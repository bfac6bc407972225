"""`ogvla-studio`: the command line. Each subcommand parses its arguments and calls the stages."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _cmd_render(args: argparse.Namespace) -> int:
    import numpy as np
    import trimesh
    from PIL import Image

    from ogvla_model.cloud import fuse
    from ogvla_model.ortho import canonical_views
    from ogvla_model.render import render_views
    from ogvla_model.session import Session

    session = Session(args.session)
    obs = session.observation(args.frame)
    cloud = fuse(obs.frames, session.workspace, frame_index=args.frame)
    views = render_views(cloud, canonical_views(session.workspace, resolution=args.resolution), args.splat_radius)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    trimesh.PointCloud(cloud.points, colors=np.concatenate([cloud.colors, np.full((len(cloud), 1), 255, np.uint8)], 1)).export(out / "cloud.ply")
    for name, rgb in zip(views.names, views.rgb):
        Image.fromarray(rgb).save(out / f"{name}.png")
    coverage = " ".join(f"{k}={v:.0%}" for k, v in views.coverage.items())
    print(f"{session.name} frame {args.frame}: {len(cloud)} points kept; coverage {coverage}; wrote {out}/cloud.ply and {len(views.names)} views")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from ogvla_model import benchmarks

    from . import bench as studio_bench

    module = studio_bench if args.what in ("rerun", "studio") else benchmarks
    result = getattr(module, f"bench_{args.what}")(repeats=args.repeats)
    print(json.dumps(result, indent=2))
    return 0


def _cmd_synth(args: argparse.Namespace) -> int:
    from ogvla_model.synthetic import write_pickup_session

    path = write_pickup_session(args.out, seed=args.seed, num_frames=args.frames, resolution=args.resolution)
    print(f"wrote synthetic session {path} ({args.frames} frames)")
    return 0


def _cmd_record(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ogvla_model.sim.record import record_episode
    from ogvla_model.sim.source import SimSource
    from ogvla_model.sim.tasks import task_spec

    spec = task_spec(args.task)
    spec.goal_values(args.split)
    source = SimSource(spec, cameras=args.cameras, resolution=args.resolution)
    out = Path(args.out)
    try:
        for ep in range(args.episodes):
            seed = spec.seed_for(args.split, ep, args.seed)
            path = out if args.episodes == 1 else out / f"{args.task}-{args.split}-seed{seed}"
            with tqdm(desc=f"record {path.name}", unit="frame") as bar:
                record_episode(source, path, seed, args.split, progress=lambda n: bar.update(1))
            print(f"wrote {path}")
    finally:
        source.close()
    return 0


def _make_policy(name: str, resolution: int, steps: int = 20, guidance: float = 7.0):
    from ogvla_model.policy import OraclePolicy

    from .policies import learned_policy

    if name == "oracle":
        return lambda source, expert: OraclePolicy(expert.next_keyframe, source.workspace, resolution=resolution)
    policy = learned_policy(name, steps, guidance)  # load (or connect) once, reuse per episode

    def make(source, expert):
        policy.workspace = source.workspace
        return policy

    return make


def _cmd_eval(args: argparse.Namespace) -> int:
    from ogvla_model import atomic
    from ogvla_model.eval import evaluate, format_table, summarize, to_json

    make_policy = _make_policy(args.policy, args.view_resolution, args.steps, args.guidance)
    logger = None
    if args.rrd:
        from ogvla_studio.rerun_log import RerunLogger

        logger = RerunLogger(args.rrd)
    results = []
    try:
        for split in args.split:
            results += evaluate(args.task, split, make_policy, args.episodes, args.seed, args.runs,
                                args.resolution, logger=logger)
    finally:
        if logger:
            logger.close()
    rows = summarize(results)
    print(format_table(rows))
    for row in rows:
        for f in row["failures"]:
            print(f"  {row['task']}/{row['split']}: {f}")
    if args.json:
        atomic.write_json(args.json, to_json(results))
        print(f"wrote {args.json}")
    if args.rrd:
        print(f"wrote {args.rrd}")
    return 0


def _cmd_studio(args: argparse.Namespace) -> int:
    from ogvla_studio.studio.app import serve

    from .policies import check_name

    check_name(args.policy)
    return serve(args)


def _cmd_serve(args: argparse.Namespace) -> int:
    from .server import serve

    return serve(args)


def _cmd_annotate(args: argparse.Namespace) -> int:
    from ogvla_studio.studio.app import annotate

    return annotate(args)


def _cmd_predict(args: argparse.Namespace) -> int:
    import numpy as np
    from PIL import Image

    from ogvla_model.policy import OraclePolicy
    from ogvla_model.session import Session

    from .policies import learned_policy

    session = Session(args.session)
    obs = session.observation(args.frame)
    truth = session.keyframe_after(args.frame)
    if args.policy == "oracle":
        if truth is None:
            raise ValueError(f"{args.session}: no annotated keyframe after frame {args.frame} for the oracle")
        policy = OraclePolicy(lambda: truth, session.workspace)
    else:
        policy = learned_policy(args.policy, args.steps, args.guidance, session.workspace)
    pred = policy.predict(obs)
    result = {"keyframe": pred.keyframe.to_json(), "confidence": pred.decoded.confidence, "odd_views": pred.decoded.odd_views,
              "text": pred.text}
    if truth is not None:
        result["position_error_m"] = float(np.linalg.norm(pred.keyframe.position - truth.position))
        result["rotation_error_deg"] = pred.keyframe.rotation_error_deg(truth)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        for cam, img in zip(pred.views.cameras, pred.images):
            Image.fromarray(img).save(out / f"{cam.name}_annotated.png")
    if args.rrd:
        from ogvla_studio.rerun_log import RerunLogger, log_prediction

        logger = RerunLogger(args.rrd, pred.views.names, application_id="ogvla-predict")
        log_prediction(logger.rec, obs, pred, truth)
        logger.log_text(json.dumps(result))
        logger.close()
    print(json.dumps(result, indent=2))
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from ogvla_model.network.config import preset
    from ogvla_model.network.dataset import Samples, build, is_samples
    from ogvla_model.network.train import TrainOptions, train
    from ogvla_model.session import find_sessions

    cfg = preset(args.preset)
    exported = [Samples.load(p) for p in args.data if is_samples(p)]  # `ogvla-studio export --format training`
    sessions = find_sessions([p for p in args.data if not is_samples(p)])
    if not sessions and not exported:
        raise ValueError(f"no sessions or exported training datasets found in {args.data}")
    parts = exported + ([build(sessions, cfg.image_size, cfg.codec_mode, args.augmentations, args.extra_states, args.seed)]
                        if sessions else [])
    samples = Samples.concatenate(parts)
    if samples.views.shape[2] != cfg.image_size:
        raise ValueError(f"the data has {samples.views.shape[2]} px views; the {args.preset} preset needs {cfg.image_size} px "
                         f"(export with --image-size {cfg.image_size})")
    print(f"{len(samples)} samples from {len(sessions)} sessions and {len(exported)} exported datasets")
    opts = TrainOptions(steps=args.steps, batch_size=args.batch_size, lr=args.lr, save_every=args.save_every, seed=args.seed)
    result = train(samples, args.out, cfg, opts, resume=args.resume)
    last = result["history"][-1] if result["history"] else {}
    print(f"wrote {args.out} after {args.steps} steps; last loss {last.get('loss', float('nan')):.4f}")
    return 0


def _cmd_import(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from .datasets.folder_import import import_folder

    with tqdm(desc=f"import {Path(args.dump).name}", unit="frame") as bar:
        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        result = import_folder(args.dump, args.out, args.depth_scale_m, progress)
    for message in result.skipped:
        print(f"skipped: {message}", file=sys.stderr)
    print(f"wrote {result.session} ({result.frames} frames, {len(result.skipped)} skipped)")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from ogvla_model.session import find_sessions

    sessions = find_sessions(args.session)
    if not sessions:
        raise ValueError(f"no sessions found in {args.session}")
    if args.format == "lerobot":
        from .datasets.lerobot_export import export_lerobot

        result = export_lerobot(sessions, args.out)
    else:
        from .datasets.training_export import export_training

        result = export_training(sessions, args.out, args.image_size, augmentations=args.augmentations,
                                 extra_fraction=args.extra_states, seed=args.seed)
    print(json.dumps(result, indent=2))
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ogvla-studio", description="OG-VLA: run, inspect, debug and teach a 3D-aware VLA.")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("render", help="fuse one frame of a session and render the four canonical views")
    r.add_argument("--session", required=True, help="session folder")
    r.add_argument("--frame", type=int, default=0)
    r.add_argument("--out", required=True, help="output folder (cloud.ply and <view>.png)")
    r.add_argument("--resolution", type=int, default=224)
    r.add_argument("--splat-radius", type=int, default=1)
    r.set_defaults(func=_cmd_render)

    b = sub.add_parser("bench", help="benchmarks; print JSON of median milliseconds")
    b.add_argument("what", choices=["geometry", "codec", "rerun", "studio", "model"])
    b.add_argument("--repeats", type=int, default=30)
    b.set_defaults(func=_cmd_bench)

    rec = sub.add_parser("record", help="record scripted demonstrations in the simulator as sessions")
    rec.add_argument("--task", default="pickup")
    rec.add_argument("--split", default="train")
    rec.add_argument("--episodes", type=int, default=1)
    rec.add_argument("--seed", type=int, default=0)
    rec.add_argument("--out", required=True, help="the session folder (one episode) or a folder of sessions")
    rec.add_argument("--cameras", nargs="+", default=None, help="default: the task's five cameras")
    rec.add_argument("--resolution", type=int, default=128)
    rec.set_defaults(func=_cmd_record)

    ev = sub.add_parser("eval", help="closed-loop evaluation in the simulator")
    ev.add_argument("--task", default="pickup")
    ev.add_argument("--split", nargs="+", default=["novel_pose"])
    ev.add_argument("--policy", default="oracle", help="'oracle', 'demo', a checkpoint folder or a model server URL")
    ev.add_argument("--episodes", type=int, default=20)
    ev.add_argument("--runs", type=int, default=1, help="independent runs (seeds seed..seed+runs-1); std is over runs")
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--resolution", type=int, default=128, help="camera resolution")
    ev.add_argument("--view-resolution", type=int, default=224, help="orthographic view resolution")
    ev.add_argument("--steps", type=int, default=20, help="diffusion steps (checkpoint policies)")
    ev.add_argument("--guidance", type=float, default=7.0, help="guidance scale (checkpoint policies)")
    ev.add_argument("--rrd", default=None, help="write a Rerun recording here")
    ev.add_argument("--json", default=None, help="write the results as JSON here")
    ev.set_defaults(func=_cmd_eval)

    pr = sub.add_parser("predict", help="one prediction on a session frame (JSON out; --rrd for a Rerun file)")
    pr.add_argument("--session", required=True)
    pr.add_argument("--frame", type=int, default=0)
    pr.add_argument("--policy", default="oracle", help="'oracle', 'demo', a checkpoint folder or a model server URL")
    pr.add_argument("--steps", type=int, default=20)
    pr.add_argument("--guidance", type=float, default=7.0)
    pr.add_argument("--out", default=None, help="write the annotated images here")
    pr.add_argument("--rrd", default=None, help="write a Rerun recording of the prediction here")
    pr.set_defaults(func=_cmd_predict)

    tr = sub.add_parser("train", help="train OG-VLA on sessions (accelerate; `accelerate launch` for several GPUs)")
    tr.add_argument("--data", nargs="+", required=True,
                    help="session folders, folders of sessions, or datasets from `export --format training`")
    tr.add_argument("--preset", default="tiny", choices=["tiny", "paper"])
    tr.add_argument("--steps", type=int, default=1000)
    tr.add_argument("--out", required=True, help="checkpoint folder (rewritten at every save)")
    tr.add_argument("--resume", action="store_true", help="continue from the checkpoint in --out")
    tr.add_argument("--batch-size", type=int, default=4)
    tr.add_argument("--lr", type=float, default=3e-4)
    tr.add_argument("--augmentations", type=int, default=10, help="SE(3) augmentations per keyframe (paper: 10)")
    tr.add_argument("--extra-states", type=float, default=0.0, help="also train from the first fraction of each motion (paper: 0.2)")
    tr.add_argument("--save-every", type=int, default=200)
    tr.add_argument("--seed", type=int, default=0)
    tr.set_defaults(func=_cmd_train)

    st = sub.add_parser("studio", help="the browser workbench (viser)")
    st.add_argument("--session", default=None, help="session folder to open")
    st.add_argument("--sessions-root", default="sessions", help="folder the session picker lists")
    st.add_argument("--policy", default="oracle", help="'oracle', 'demo', a checkpoint folder or a model server URL")
    st.add_argument("--checkpoints-root", default="checkpoints", help="folder whose checkpoints the browser may choose")
    st.add_argument("--host", default="127.0.0.1", help="bind address (default: this machine only)")
    st.add_argument("--port", type=int, default=8080)
    st.add_argument("--push-port", type=int, default=None, help="accept pushed observations on this port (POST /push)")
    st.set_defaults(func=_cmd_studio)

    sv = sub.add_parser("serve", help="serve a checkpoint's predictions over gradio (for RemotePolicy)")
    sv.add_argument("--checkpoint", default="demo", help="checkpoint folder, or 'demo' (the shipped one, the default)")
    sv.add_argument("--host", default="127.0.0.1", help="bind address (default: this machine only)")
    sv.add_argument("--port", type=int, default=7860)
    sv.add_argument("--steps", type=int, default=20, help="diffusion steps")
    sv.add_argument("--guidance", type=float, default=7.0)
    sv.add_argument("--seed", type=int, default=0, help="the sampler's seed (the same for every request)")
    sv.set_defaults(func=_cmd_serve)

    an = sub.add_parser("annotate", help="the studio in annotation mode on one recording")
    an.add_argument("session", help="session folder (a recording with trajectory.npz)")
    an.add_argument("--host", default="127.0.0.1", help="bind address (default: this machine only)")
    an.add_argument("--port", type=int, default=8080)
    an.set_defaults(func=_cmd_annotate)

    im = sub.add_parser("import", help="import a real-robot folder dump (RGB + uint16 depth PNGs, cameras.json, poses.csv)")
    im.add_argument("dump", help="the folder (layout: docs/DATASETS.md)")
    im.add_argument("--out", required=True, help="the session folder to write")
    im.add_argument("--depth-scale-m", type=float, default=None, help="metres per depth unit, if cameras.json lacks it")
    im.set_defaults(func=_cmd_import)

    ex = sub.add_parser("export", help="export annotated sessions as a training dataset or a LeRobot v3 dataset")
    ex.add_argument("session", nargs="+", help="session folders, or folders of sessions")
    ex.add_argument("--format", choices=["training", "lerobot"], required=True)
    ex.add_argument("--out", required=True, help="a new folder")
    ex.add_argument("--image-size", type=int, default=64, help="training: view size (the tiny preset's 64)")
    ex.add_argument("--augmentations", type=int, default=10, help="training: SE(3) augmentations per keyframe")
    ex.add_argument("--extra-states", type=float, default=0.0, help="training: also the first fraction of each motion (paper: 0.2)")
    ex.add_argument("--seed", type=int, default=0)
    ex.set_defaults(func=_cmd_export)

    s = sub.add_parser("synth", help="write a synthetic tabletop pickup session (no simulator needed)")
    s.add_argument("--out", required=True)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--frames", type=int, default=12)
    s.add_argument("--resolution", type=int, default=128)
    s.set_defaults(func=_cmd_synth)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileNotFoundError, FileExistsError, IndexError, KeyError, RuntimeError) as e:
        print(f"ogvla-studio {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
