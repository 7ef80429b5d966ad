"""
Why some training seeds of a Table 2 row fail: ``python -m sb3_marl.experiments.table2.seed_diagnosis --rows
maddpg_tuned maddpg_2updates --scenario 5v3`` writes ``results/table2_<scenario>_diagnosis.md``, a section per row.

Per seed (each run folder ``runs/<row>_<scenario>_s<k>``): the final deterministic evaluation (``result.json``), the
training curve in blocks of :data:`WINDOW` episodes (``episode_blocks.csv``, :mod:`sb3_marl.experiments.core.blocks`),
and, from the run's final model while its zip is there (``diagnosis.json`` keeps the figures for a results folder
without zips), the capture statistics and the critic's values on :data:`EPISODES` deterministic episodes: each agent's
``Q(o_0, a_0)`` at an episode's first step beside the discounted return it then collected (the same shaped reward
and ``gamma`` the critic learns).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from scipy import stats

from sb3_marl.experiments.core.blocks import TIMESTEPS, load_blocks
from sb3_marl.experiments.table2.seeds import SPREAD_METRICS, SeedEvaluation, beats_paper_row, paper_value

#: Training episodes per block of the curve.
WINDOW = 500
#: The curve's metrics.
CURVE = ("MHR", "MSR", "captures")
#: Deterministic episodes of the model's figures and their seed: a fresh one (the final evaluation's is 10000; no
#: configuration was chosen on these episodes).
EPISODES, EVAL_SEED = 1000, 20000
#: The per-run file of the model's figures.
DIAGNOSIS_FILE = "diagnosis.json"


def critic_statistics(model: Any, env: Any, episodes: int = EPISODES, seed: int = EVAL_SEED) -> dict[str, float]:
    """
    Play deterministic episodes; at each copy's first step take the critic's value of the joint action, then the
    discounted shaped return each agent collects.

    :param model: a MADDPG/DDPG model
    :param env: its multi-agent VecEnv (``layout`` gives the copies)
    :param episodes: copy episodes
    :param seed: seed of the copies
    :return: MHR and MSR (fractions), mean ``Q(o_0, a_0)``, mean return, their mean difference (the critic's bias),
        captures and hits per episode, the mean step of a capture
    """
    layout = env.layout
    n, k = layout.n_copies, layout.n_agents
    env.seed(seed)
    obs = env.reset()
    q0, returns, discount = np.zeros((n, k)), np.zeros((n, k)), np.ones(n)
    start = np.ones(n, dtype=bool)
    rows: list[tuple[float, float]] = []
    captures: list[float] = []
    hits: list[float] = []
    mhr: list[float] = []
    msr: list[float] = []
    steps: list[float] = []
    while len(rows) < episodes:
        actions, _ = model.predict(obs, deterministic=True)
        if start.any():
            with th.no_grad():
                joint_obs = th.as_tensor(obs, dtype=th.float32).reshape(n, k, -1)
                joint_act = th.as_tensor(actions, dtype=th.float32).reshape(n, k, -1)
                q = model.policy.critic(joint_obs, joint_act).numpy()
            q0[start], returns[start], discount[start] = q[start], 0.0, 1.0
        obs, rewards, dones, infos = env.step(actions)
        returns += discount[:, None] * np.asarray(rewards).reshape(n, k)
        discount *= model.gamma
        start = np.asarray(dones).reshape(n, k)[:, 0]
        for copy in np.flatnonzero(start):
            episode = infos[copy * k].get("episode", {})
            metrics = episode.get("metrics", {})
            rows.append((float(q0[copy].mean()), float(returns[copy].mean())))
            captures.append(float(metrics.get("captures", np.nan)))
            hits.append(float(metrics.get("hits", np.nan)))
            mhr.append(float(metrics.get("MHR", np.nan)))
            msr.append(float(metrics.get("MSR", np.nan)))
            steps.extend(float(s) for s in metrics.get("capture_steps", []))
    q_values, realized = np.array(rows[:episodes]).T
    return {
        "MHR": float(np.nanmean(mhr[:episodes])),
        "MSR": float(np.nanmean(msr[:episodes])),
        "q0": float(q_values.mean()),
        "return0": float(realized.mean()),
        "critic_bias": float((q_values - realized).mean()),
        "captures": float(np.nanmean(captures[:episodes])),
        "hits": float(np.nanmean(hits[:episodes])),
        "capture_step": float(np.mean(steps)) if steps else float("nan"),
    }


def model_figures(run_dir: Path) -> dict[str, float] | None:
    """
    :param run_dir: a run folder
    :return: the model's figures (:func:`critic_statistics`), computed from its zip (and written to
        ``diagnosis.json``) when it is there, else read from ``diagnosis.json`` (None: neither)
    """
    saved = run_dir / DIAGNOSIS_FILE
    result = json.loads((run_dir / "result.json").read_text())
    model_path = run_dir / str(result.get("model_path", ""))
    if not result.get("model_path") or not model_path.is_file():
        return json.loads(saved.read_text()) if saved.is_file() else None
    from sb3_marl import load, make_vec_env  # the envs' registry and torch models only when a zip is read

    env = make_vec_env(result["env_id"], n_envs=16, env_kwargs=result["config_yml"].get("env_kwargs", {}))
    figures = critic_statistics(load(model_path, env=env), env)
    env.close()
    saved.write_text(json.dumps(figures, indent=1) + "\n")
    return figures


def _cell(value: float | None, digits: int = 1, factor: float = 1.0) -> str:
    return "?" if value is None or not np.isfinite(value) else f"{factor * value:.{digits}f}"


def render(results: Path, rows: list[str], scenario: str, marks: tuple[int, ...] = (250_000, 500_000, 750_000)) -> str:
    """
    :param results: the results folder (``runs/`` inside)
    :param rows: Table 2 rows (e.g. ``maddpg_tuned``)
    :param scenario: ``2v2`` ... ``6v4``
    :param marks: agent-steps at which the training curve is shown (the block ending last before each)
    :return: the report
    """
    lines = [
        f"# Table 2, {scenario}: where the spread over training seeds comes from",
        "",
        f"Generated by `python -m sb3_marl.experiments.table2.seed_diagnosis --rows {' '.join(rows)} --scenario "
        f"{scenario}`. Final evaluation: the run's `final_eval` (1000 deterministic episodes, seed 10000). Training "
        f"MSR: the training episodes (stochastic actions) in blocks of {WINDOW}. Captures, hits and critic values: the "
        f"final model on {EPISODES} fresh deterministic episodes (seed {EVAL_SEED}), `?` where the run's zip was not kept; Q "
        "is the critic's value of the first joint action, return the discounted shaped return the agents then "
        "collected (mean over agents and episodes).",
    ]
    for row in rows:
        lines += ["", *_section(results, row, scenario, marks)]
    return "\n".join(lines) + "\n"


def _section(results: Path, row: str, scenario: str, marks: tuple[int, ...]) -> list[str]:
    """:return: a row's table (:func:`render`)"""
    paper_mhr, paper_msr = (paper_value(scenario, row, m) or (float("nan"), 0.0) for m in SPREAD_METRICS)
    head = ["seed", "MHR %", "MSR %", "beats paper", f"MHR % seed {EVAL_SEED}", f"MSR % seed {EVAL_SEED}", "beats paper"]
    head += [f"train MSR % @{m // 1000}k" for m in marks]
    head += ["train MSR % last", "captures / ep", "capture step", "hits / ep", "Q(o0,a0)", "return", "critic bias"]
    lines = [
        f"## `{row}`",
        "",
        f"Paper's row: MHR {paper_mhr[0]:.2f} %, MSR {paper_msr[0]:.2f} %.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    runs = sorted(
        (p for p in (results / "runs").glob(f"{row}_{scenario}_s*") if (p / "result.json").is_file()),
        key=lambda p: int(p.name.rsplit("_s", 1)[1]),
    )
    pairs: list[tuple[float, float]] = []  # (training MSR at the middle mark, final MSR)
    for run in runs:
        seed = int(run.name.rsplit("_s", 1)[1])
        evaluation = SeedEvaluation.from_result(seed, json.loads((run / "result.json").read_text()))
        final = dict(evaluation.values) if evaluation is not None else {}
        blocks = load_blocks(run, WINDOW, CURVE, TIMESTEPS)
        curve: list[float | None] = []
        for mark in (*marks, None):
            if blocks is None or not len(blocks):
                curve.append(None)
                continue
            before = blocks if mark is None else blocks[blocks[TIMESTEPS] <= mark]
            curve.append(float(before["MSR"].iloc[-1]) if len(before) else None)
        fig = model_figures(run) or {}
        fresh = {m: 100 * fig[m] for m in SPREAD_METRICS if m in fig}  # in %, as the final evaluation's values
        cells = [str(seed)]
        for values in (final, fresh):
            if len(values) < len(SPREAD_METRICS):
                cells += ["?", "?", "?"]
                continue
            beats = beats_paper_row(scenario, row, values)
            cells += [_cell(values["MHR"], 2), _cell(values["MSR"], 1), "?" if beats is None else "yes" if beats else "**no**"]
        cells += [_cell(v, 1, 100) for v in curve]
        cells += [_cell(fig.get(k), 2) for k in ("captures", "capture_step", "hits", "q0", "return0", "critic_bias")]
        lines.append("| " + " | ".join(cells) + " |")
        middle = curve[len(marks) // 2]
        if middle is not None and "MSR" in final:
            pairs.append((middle, final["MSR"]))
    if len(pairs) > 2:
        r, p = stats.pearsonr(*zip(*pairs, strict=True))
        lines += [
            "",
            f"Final MSR against the training MSR at {marks[len(marks) // 2] // 1000}k agent-steps over the {len(pairs)} "
            f"seeds: Pearson r = {r:.2f} (p = {p:.3g}, `scipy.stats.pearsonr`).",
        ]
    return lines


def main(argv: list[str] | None = None) -> None:
    """The command line: ``--rows``, ``--scenario``, ``--results``."""
    parser = argparse.ArgumentParser(prog="python -m sb3_marl.experiments.table2.seed_diagnosis", description=__doc__)
    parser.add_argument("--rows", nargs="+", default=["maddpg_tuned", "maddpg_2updates"], help="Table 2 rows")
    parser.add_argument("--scenario", default="5v3", choices=("2v2", "3v2", "5v3", "6v4"))
    parser.add_argument("--results", type=Path, default=Path("results"), help="results folder")
    args = parser.parse_args(argv)
    out = args.results / f"table2_{args.scenario}_diagnosis.md"
    out.write_text(render(args.results, args.rows, args.scenario))
    print(out)


if __name__ == "__main__":
    main()
