"""``enjoy.py``: load a trained zip, run it for ``-n`` timesteps, print the metrics, render or record (rl-zoo3's flags)."""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from sb3_marl.cli.args import add_env_arguments, add_unsafe_load_argument, check_names, fail
from sb3_marl.evaluation import EvaluationResult, env_summary, model_policy, seed_evaluation
from sb3_marl.pretrained import pretrained_path, pretrained_run
from sb3_marl.registry import ALGOS, TEAMS_ALGO
from sb3_marl.run_loading import LOAD_ERRORS, describe_load_error, env_for_model, find_model
from sb3_marl.saving import load, read_model_metadata
from sb3_marl.team_evaluation import add_pairing_arguments, build_pairing, find_team_run
from sb3_marl.vec_env.env_factory import env_class_of
from sb3_marl.vec_env.layout import AgentLayout
from sb3_marl.video import write_video

DEFAULT_ALGO = "ppo"


def build_parser() -> argparse.ArgumentParser:
    """:return: the parser (rl-zoo3's enjoy flags: ``-n`` counts timesteps of the VecEnv)"""
    p = argparse.ArgumentParser(prog="enjoy.py", description="Run a trained multi-agent policy.")
    p.add_argument(
        "--algo",
        type=str,
        default=None,
        help=f"algorithm: {', '.join(sorted(ALGOS))}, or {TEAMS_ALGO} (a team run's attacker and defender zips, from -f or "
        f"--pretrained) (default: the one a --model zip records, else {DEFAULT_ALGO})",
    )
    add_env_arguments(p)
    p.add_argument("-f", "--folder", type=str, default="logs", help="log folder")
    p.add_argument("--exp-id", type=int, default=0, help="run number (0: latest)")
    p.add_argument(
        "-n", "--n-timesteps", type=int, default=1000, help="timesteps to run (steps of the VecEnv: every copy steps once)"
    )
    p.add_argument("--n-envs", type=int, default=1, help="env copies run side by side")
    p.add_argument("--load-best", action="store_true", default=False, help="load best_model.zip")
    p.add_argument(
        "--load-checkpoint", type=int, default=None, help="load the checkpoint of step N (checkpoints/step_<N>/model.zip)"
    )
    p.add_argument(
        "--load-last-checkpoint", action="store_true", default=False, help="load the newest checkpoint that verifies"
    )
    p.add_argument("--model", type=str, default=None, help="zip to load (instead of -f/--exp-id)")
    p.add_argument(
        "--pretrained",
        action="store_true",
        default=False,
        help="play the trained policy shipped for --algo and --env (a shipped team pair: its attacker and defender zips)",
    )
    p.add_argument(
        "--deterministic", action="store_true", default=False, help="act with the mode (the default; --stochastic wins)"
    )
    p.add_argument("--stochastic", action="store_true", default=False, help="sample actions instead of the mode")
    p.add_argument("--seed", type=int, default=0, help="env seed (the episodes; not the model's training seed)")
    p.add_argument("--device", type=str, default="cpu", help="torch device")
    p.add_argument(
        "--no-render", action="store_true", default=False, help="no window (default: a window where a display exists)"
    )
    p.add_argument("--render", action="store_true", default=False, help="open a window even where no display is detected")
    p.add_argument("--gif", type=str, default=None, help="write frames to this .gif (or .mp4) file (no window)")
    p.add_argument("--fps", type=int, default=10, help="frames per second of the recording")
    add_pairing_arguments(p)
    add_unsafe_load_argument(p)
    return p


def has_display() -> bool:
    """:return: whether a window can be opened (``DISPLAY`` or ``WAYLAND_DISPLAY`` set)"""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def supports_human_render(env_id: str) -> bool:
    """:return: whether the env class lists ``human`` in its render modes (an entry point without metadata: assumed)"""
    try:
        metadata = getattr(env_class_of(env_id), "metadata", None)
    except Exception:  # an id check_names has not vetted yet: the load reports it
        return False
    if not isinstance(metadata, dict):
        return True
    return "human" in metadata.get("render_modes", [])


def render_mode_of(args: argparse.Namespace) -> str | None:
    """:return: ``rgb_array`` to record, ``human`` where a window can be shown (as rl-zoo3), else ``None``"""
    if args.gif:
        return "rgb_array"
    if args.render or (not args.no_render and has_display() and supports_human_render(args.env)):
        return "human"
    return None


def play(
    policy: Any,
    env: VecEnv,
    n_timesteps: int,
    deterministic: bool = True,
    render: bool = False,
    on_frame: Callable[[np.ndarray], None] | None = None,
) -> EvaluationResult:
    """
    Step the VecEnv ``n_timesteps`` times (rl-zoo3's enjoy loop) and collect the copy episodes that end.

    :param policy: an SB3 model or a policy function (:func:`sb3_marl.evaluation.model_policy`)
    :param env: a multi-agent VecEnv
    :param n_timesteps: steps of the VecEnv (each copy steps once per step)
    :param deterministic: act with the mode (a model)
    :param render: call ``env.render()`` each step
    :param on_frame: called with each rendered frame (``rgb_array`` envs)
    :return: the episodes that ended within the steps
    """
    layout = getattr(env, "layout", None)
    if not isinstance(layout, AgentLayout):
        raise TypeError("play needs a multi-agent VecEnv built by sb3_marl.make_vec_env")
    act = model_policy(policy, deterministic) if hasattr(policy, "predict") else policy
    result = EvaluationResult()
    obs = env.reset()
    state = None
    episode_start = np.ones(env.num_envs, dtype=bool)
    try:
        for _ in range(n_timesteps):
            actions, state = act(obs, state, episode_start, env)
            obs, _, dones, infos = env.step(actions)
            episode_start = dones
            for copy in range(layout.n_copies):
                episode = infos[copy * layout.n_agents].get("episode")
                if episode is not None:
                    result.returns.append(float(episode["r"]))
                    result.lengths.append(int(episode["l"]))
                    result.metrics.append(dict(episode.get("metrics", {})))
            if render or on_frame is not None:
                frame = env.render()
                if on_frame is not None and frame is not None:
                    on_frame(frame)
    except KeyboardInterrupt:  # as rl-zoo3: Ctrl-C ends the run, the episodes so far are reported
        pass
    return result


#: The flags that choose the zip to play: at most one of them.
MODEL_FLAGS = ("load_best", "load_checkpoint", "load_last_checkpoint", "model", "pretrained")


def flag(dest: str) -> str:
    """:return: the option of an argument (``load_best`` -> ``--load-best``)"""
    return "--" + dest.replace("_", "-")


def check_counts(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Exit 2 for a count that cannot be right (``-n``, ``--n-envs``, ``--fps``) or flags that contradict each other."""
    chosen = [flag(dest) for dest in MODEL_FLAGS if getattr(args, dest) is not None and getattr(args, dest) is not False]
    if len(chosen) > 1:
        fail(parser, f"{' and '.join(chosen)} each choose the model to play: pass only one of them")
    if args.render and args.no_render:
        fail(parser, "--render and --no-render contradict each other: pass one of them")
    if args.n_timesteps < 1:
        fail(parser, f"-n/--n-timesteps must be a positive number of timesteps, got {args.n_timesteps}")
    if args.n_envs < 1:
        fail(parser, f"--n-envs must be a positive number of env copies, got {args.n_envs}")
    if args.fps < 1:
        fail(parser, f"--fps must be positive, got {args.fps}")


def resolve_algo(parser: argparse.ArgumentParser, args: argparse.Namespace, path: Path) -> str:
    """
    :return: the algorithm to load ``path`` with: ``--algo``, else the one the zip records, else ``ppo``
        (exit 2 if ``--algo`` contradicts the zip)
    """
    metadata = read_model_metadata(path)
    recorded = metadata.get("algo") if isinstance(metadata, dict) else None
    if args.algo is not None and isinstance(recorded, str) and recorded != args.algo:
        fail(parser, f"{path} was saved by {recorded}, not {args.algo}: pass --algo {recorded} (or leave --algo out)")
    return args.algo or (recorded if isinstance(recorded, str) else DEFAULT_ALGO)


def model_path(args: argparse.Namespace) -> Path:
    """:return: the zip the arguments name: ``--model``, ``--pretrained``, else the run of ``-f`` / ``--exp-id``"""
    if args.model:
        return Path(args.model)
    if args.pretrained:
        return pretrained_path(args.algo, args.env)
    return find_model(
        args.folder, args.algo or DEFAULT_ALGO, args.env, args.exp_id, args.load_best, args.load_checkpoint,
        args.load_last_checkpoint,
    )  # fmt: skip


def report(result: EvaluationResult, n_timesteps: int, keys: Sequence[str] | None = None, env_id: str | None = None) -> None:
    """
    Print the episodes that ended: their count, then the mean return and length and every metric (or ``keys``).

    :param result: the episodes
    :param n_timesteps: the steps run (named when no episode ended)
    :param keys: the metrics to print (default: all of them, with the return and length)
    :param env_id: the env, whose own summary of the episodes is printed too, as ``evaluate`` does (e.g. SR)
    """
    summary = result.summary()
    summary.update(env_summary(env_id, result.metrics) if result.returns else {})
    print(f"Episodes: {int(summary['episodes'])}")
    if not result.returns:
        print(f"No episode ended within {n_timesteps} timesteps: pass a larger -n/--n-timesteps")
        return
    if keys is None:
        print(f"Mean return (per agent): {summary['mean_return']:.3f} +/- {summary['std_return']:.3f}")
        print(f"Mean length: {summary['mean_length']:.1f}")
        keys = [k for k in summary if k not in ("episodes", "mean_return", "std_return", "mean_length")]
    for key in keys:
        if key in summary:
            print(f"{key}: {summary[key]:.4f}")


def main(argv: Sequence[str] | None = None) -> None:
    """
    :param argv: arguments (default: ``sys.argv[1:]``)
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    check_counts(parser, args)
    pairing = args.attacker is not None or args.defender is not None
    check_names(parser, args, check_algo=not pairing and args.algo not in (None, TEAMS_ALGO))
    try:
        teams = None if pairing else team_pair(parser, args)
    except LOAD_ERRORS as err:
        fail(parser, describe_load_error(err))
    if teams is not None:  # a team run or the shipped team pair: played as the pairing of its attacker and defender
        args.attacker, args.defender = teams.get("attacker"), teams.get("defender")
        if args.attacker is None or args.defender is None:
            fail(parser, f"a team pair plays attacker and defender zips; this one has {', '.join(teams)}")
        pairing = True
    if pairing:
        enjoy_pairing(parser, args)
        return
    render_mode = render_mode_of(args)
    try:
        path = model_path(args)
        algo = resolve_algo(parser, args, path)
        env = env_for_model(
            path, args.env, n_envs=args.n_envs, env_kwargs=args.env_kwargs, seed=args.seed, render_mode=render_mode,
            normalize=True, unsafe=args.unsafe_load,
        )  # fmt: skip
        try:
            model = load(path, env=env, device=args.device, algo=algo, unsafe=args.unsafe_load)
        except BaseException:
            env.close()
            raise
    except LOAD_ERRORS as err:
        fail(parser, describe_load_error(err))
    seed_evaluation(env, args.seed)  # after the load: SB3's load reseeds everything with the model's training seed
    frames: list[np.ndarray] = []
    print(f"Loaded {path}")
    try:
        result = play(
            model,
            env,
            args.n_timesteps,
            deterministic=not args.stochastic,  # rl-zoo3: --stochastic wins over --deterministic
            render=render_mode == "human",
            on_frame=frames.append if args.gif else None,
        )
    finally:
        env.close()
    report(result, args.n_timesteps, env_id=args.env)
    if args.gif:
        write_video(frames, args.gif, args.fps)
        print(f"Wrote {len(frames)} frames to {args.gif}")


def team_pair(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, Path] | None:
    """
    :return: team -> zip of the team run to play (``--algo teams``: the shipped pair with ``--pretrained``, else the
        run of ``-f`` / ``--exp-id``; ``--pretrained`` without ``--algo`` on an env whose shipped policy is a team
        pair: that pair), or ``None`` for a model of every agent (exit 2 for a flag that names one zip)
    :raises FileNotFoundError: for a missing run or shipped pair (:class:`~sb3_marl.pretrained.PretrainedNotFoundError`)
    """
    if args.algo == TEAMS_ALGO:
        one_zip = ("model", "load_best", "load_checkpoint", "load_last_checkpoint")
        single = [flag(dest) for dest in one_zip if getattr(args, dest) not in (None, False)]
        if single:
            fail(
                parser,
                f"{single[0]} names one zip; --algo {TEAMS_ALGO} plays a team run's zips (-f/--exp-id or --pretrained): pass "
                "--attacker ZIP --defender ZIP (without --algo) to pair zips of your choice",
            )
        if args.pretrained:
            return pretrained_run(TEAMS_ALGO, args.env).teams
        return find_team_run(args.folder, args.env, args.exp_id)
    if args.pretrained and args.algo is None:
        run = pretrained_run(None, args.env)
        return run.teams if run.model is None else None
    return None


def enjoy_pairing(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``--attacker rule|ZIP --defender random|greedy|ZIP``: play the pairing, print MAR / MHR / MSR, render or record."""
    render_mode = render_mode_of(args)
    try:
        pairing = build_pairing(
            args.env, args.attacker or "rule", args.defender or "greedy", n_envs=args.n_envs, seed=args.seed,
            env_kwargs=args.env_kwargs, deterministic=not args.stochastic, device=args.device, render_mode=render_mode,
            deterministic_action=args.deterministic_action,
        )  # fmt: skip
    except LOAD_ERRORS as err:
        fail(parser, describe_load_error(err))
    seed_evaluation(pairing.env, args.seed)  # after the zips' loads, which seed the global generators with their own
    frames: list[np.ndarray] = []
    try:
        result = play(
            pairing.policy,
            pairing.env,
            args.n_timesteps,
            render=render_mode == "human",
            on_frame=frames.append if args.gif else None,
        )
    finally:
        pairing.env.close()
    print(f"{pairing.env_id}: attackers {pairing.names['attacker']} vs defenders {pairing.names['defender']}")
    report(result, args.n_timesteps, keys=("MAR", "MHR", "MSR", "MAR_attackers", "MAR_defenders"))
    if args.gif:
        write_video(frames, args.gif, args.fps)
        print(f"Wrote {len(frames)} frames to {args.gif}")


if __name__ == "__main__":
    main()
