"""``ppc-campaign``: Monte Carlo robustness of a parameter set, on a Dask cluster.

    ppc-campaign --params FILE --runs N --seed S --out DIR [--scheduler ADDRESS]
                 [--workers W] [--compare FILE2 ...] [--duration S] [--checks]
                 [--payload LO:HI] [--mass-scale LO:HI] [--friction LO:HI]
                 [--delay-mean D|LO:HI] [--delay-jitter J] [--noise-q STD] [--noise-qd STD]
                 [--disturbance-scale LO:HI]

Each of the N runs draws its factors (:data:`~ppc_sim_pkg.core.robustness.FACTORS`: a
number is fixed, ``LO:HI`` uniform per run) from the seed alone and runs the preset offline
(:func:`~ppc_sim_pkg.core.runners.run_sampled`: the nodes' own supervisor, law and plant,
the robot's limits watching), the controller keeping the nominal model. ``--compare`` runs
the same draws on more presets. The runs go through :class:`~ppc_sim_pkg.compute.Compute`:
a local Dask cluster of this machine's cores, or ``--scheduler tcp://HOST:8786``, a cluster
started with ``dask scheduler`` and ``dask worker`` (``ppc_msgs_notes/campaigns.md``). The
same inputs give the same ``campaign.json`` on either.

Output: a summary table (side by side with ``--compare``), and in DIR ``campaign.json``
(inputs, every run's draws and row, each preset's summary; keys in a fixed order, so two
campaigns diff line by line; no timing), ``margin_histogram.png`` and
``success_by_factor.png``. The timing (wall time, runs per second, the cluster) is printed.

Exit status: 0 after a campaign (a lost funnel is a result), 2 for bad input (a preset that
does not load, a bad range, a scheduler that does not answer).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ppc_controller_pkg.core.errors import ParameterError, PpcError

from .cli_options import add_params_option
from .compute import Compute, ComputeError
from .core.robustness import (
    FACTORS,
    CampaignSpec,
    RunTask,
    parse_range,
    run_task,
    summarise,
    tasks,
)
from .core.scenario import Scenario, load_scenario
from .output_paths import check_writable

JSON_NAME = "campaign.json"
HISTOGRAM_NAME = "margin_histogram.png"
SUCCESS_NAME = "success_by_factor.png"
SUCCESS_BINS = 5  # bins of each drawn factor in the success-rate figure


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ppc-campaign",
        description="Monte Carlo robustness of a preset: N runs, each with its own draw of "
                    "payload, link masses, friction, command delay and jitter, sensor noise "
                    "and disturbance scale; through Dask (a local cluster, or --scheduler).")
    add_params_option(p)
    p.add_argument("--runs", type=int, required=True, help="number of runs (>= 1)")
    p.add_argument("--seed", type=int, required=True,
                   help="campaign seed (>= 0): the same seed gives the same draws and rows")
    p.add_argument("--out", required=True, help="directory for campaign.json and the figures")
    p.add_argument("--scheduler", default=None,
                   help="address of a running Dask scheduler (tcp://HOST:8786); default: a "
                        "local cluster of this machine's cores")
    p.add_argument("--workers", type=int, default=None,
                   help="local cluster: worker processes (default: one per core)")
    p.add_argument("--compare", nargs="+", default=[], metavar="FILE",
                   help="more presets run on the same draws, printed side by side")
    p.add_argument("--duration", type=float, default=None,
                   help="simulated time of each run [s] (default: the preset's)")
    p.add_argument("--checks", action="store_true",
                   help="also run the supervisor's sampled-data checks in each run (slower)")
    for f in FACTORS:
        low, high = f.default
        default = f"{low:g}" if low == high else f"{low:g}:{high:g}"
        p.add_argument(f.option, default=None, metavar="X|LO:HI",
                       help=f"{f.help} [{f.unit}]; a number is fixed, LO:HI uniform per run "
                            f"(default {default})")
    return p


def _spec(args: argparse.Namespace) -> CampaignSpec:
    ranges = {}
    for f in FACTORS:
        text = getattr(args, f.option[2:].replace("-", "_"))
        if text is not None:
            ranges[f.name] = parse_range(f, text)
    return CampaignSpec(runs=args.runs, seed=args.seed, ranges=ranges, checks=args.checks,
                        duration=args.duration)


def _presets(paths: Sequence[str]) -> list[tuple[str, Scenario]]:
    out = []
    names: set[str] = set()
    for path in paths:
        if not Path(path).is_file():
            raise ParameterError(f"params file {path} not found")
        name = Path(path).stem
        if name in names:
            raise ParameterError(f"preset {name!r} given twice (--params and --compare)")
        names.add(name)
        scenario = load_scenario(path)
        scenario.make_model()  # a URDF that does not load is bad input, refused here
        out.append((name, scenario))
    return out


def _plain(value: Any) -> Any:
    """``value`` with NaN and inf as None (JSON has no such numbers)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def campaign_document(spec: CampaignSpec, presets: Sequence[tuple[str, Scenario]],
                      paths: Sequence[str], rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The content of ``campaign.json`` (fixed key order, plain JSON values)."""
    out: dict[str, Any] = {"tool": "ppc-campaign", "inputs": spec.as_dict(), "presets": []}
    out["inputs"]["presets"] = [{"name": name, "params": str(path)}
                                for (name, _), path in zip(presets, paths, strict=True)]
    for name, _ in presets:
        mine = [r for r in rows if r["preset"] == name]
        out["presets"].append({"name": name, "summary": summarise(mine), "runs": mine})
    plain: dict[str, Any] = _plain(out)
    return plain


def _cell(value: Any, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}g}"


def summary_table(document: dict[str, Any]) -> str:
    """The summaries side by side, one column per preset."""
    presets = document["presets"]
    rows: list[tuple[str, list[str]]] = []

    def add(label: str, get: Any) -> None:
        rows.append((label, [get(p["summary"]) for p in presets]))

    add("runs", lambda s: str(s["runs"]))
    add("funnel held", lambda s: f"{s['held']}/{s['runs']} ({100 * s['held_rate']:.0f} %)")
    add("speed, rate kept", lambda s: f"{s['limits_held']}/{s['runs']} "
                                      f"({100 * s['limits_held_rate']:.0f} %)")
    add("effort kept", lambda s: f"{s['effort_held']}/{s['runs']} "
                                 f"({100 * s['effort_held_rate']:.0f} %)")
    add("all (ok)", lambda s: f"{s['ok']}/{s['runs']} ({100 * s['ok_rate']:.0f} %)")
    add("first loss [s]", lambda s: _cell(s["first_violation_t"], 4))
    add("margin/width min", lambda s: _cell(s["min_margin_fraction"]["min"]))
    add("margin/width p5", lambda s: _cell(s["min_margin_fraction"]["p5"]))
    add("margin/width median", lambda s: _cell(s["min_margin_fraction"]["median"]))
    add("|e(T)| median", lambda s: _cell(s["final_error_max"]["median"]))
    add("|e(T)| max", lambda s: _cell(s["final_error_max"]["max"]))
    add("peak torque max [N m]", lambda s: _cell(s["peak_torque"]["max"], 4))
    add("peak torque rate [N m/s]", lambda s: _cell(s["peak_torque_rate_max"], 4))
    add("peak speed / limit", lambda s: _cell(s["peak_speed_ratio_max"]))
    names = [p["name"] for p in presets]
    width = max(len(label) for label, _ in rows) + 2
    cols = [max(len(n), *(len(r[1][i]) for r in rows)) + 2 for i, n in enumerate(names)]
    lines = [" " * width + "".join(n.rjust(c) for n, c in zip(names, cols, strict=True))]
    lines += [label.ljust(width) + "".join(v.rjust(c) for v, c in zip(values, cols, strict=True))
              for label, values in rows]
    return "\n".join(lines)


def write_figures(document: dict[str, Any], out: Path) -> list[Path]:
    """The margin histogram and the success rate against each drawn factor (PNG, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    presets = document["presets"]
    factors = document["inputs"]["factors"]
    drawn = [name for name, f in factors.items() if f["distribution"] == "uniform"]
    paths = []
    fig, ax = plt.subplots(figsize=(7, 4))
    margins = {p["name"]: [r["min_margin_fraction"] for r in p["runs"]
                           if r["min_margin_fraction"] is not None] for p in presets}
    every = [m for values in margins.values() for m in values]
    bins: list[float] | int = (np.histogram_bin_edges(every, bins=20).tolist() if every
                               else 20)  # one set of bins for every preset
    for name, values in margins.items():
        ax.hist(values, bins=bins, alpha=0.6, label=name)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("smallest margin over the run / funnel width [-] (<= 0: lost)")
    ax.set_ylabel("runs")
    ax.set_title(f"{presets[0]['summary']['runs']} runs, seed {document['inputs']['seed']}")
    ax.legend()
    fig.tight_layout()
    paths.append(out / HISTOGRAM_NAME)
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    cols = max(len(drawn), 1)
    fig, axes = plt.subplots(1, cols, figsize=(3.2 * cols, 3.2), squeeze=False)
    for ax, name in zip(axes[0], drawn, strict=False):
        low, high = factors[name]["low"], factors[name]["high"]
        edges = np.linspace(low, high, SUCCESS_BINS + 1)
        centres = 0.5 * (edges[:-1] + edges[1:])
        for p in presets:
            drawn_values = np.array([r["draws"][name] for r in p["runs"]])
            ok = np.array([r["ok"] for r in p["runs"]], dtype=float)
            index = np.clip(np.searchsorted(edges, drawn_values, side="right") - 1, 0,
                            SUCCESS_BINS - 1)
            rate = [float(np.mean(ok[index == b])) if np.any(index == b) else np.nan
                    for b in range(SUCCESS_BINS)]
            ax.plot(centres, rate, "o-", label=p["name"])
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(f"{name} [{factors[name]['unit']}]")
        ax.set_ylabel("funnel and limits held [-]")
    if not drawn:
        axes[0][0].text(0.5, 0.5, "no factor drawn (every range fixed)", ha="center")
    axes[0][0].legend(fontsize="small")
    fig.tight_layout()
    paths.append(out / SUCCESS_NAME)
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def run_campaign(compute: Compute, campaign_tasks: Sequence[RunTask]) -> list[dict[str, Any]]:
    """Every task's row through ``compute``, in the tasks' order."""
    return compute.map(run_task, campaign_tasks)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ppc-campaign``; returns the exit status (0 campaign, 2 bad input)."""
    args = _parser().parse_args(argv)
    paths = [args.params, *args.compare]
    try:
        spec = _spec(args)
        presets = _presets(paths)
        work = tasks(spec, presets)
        out = check_writable(args.out, option="--out", directory=True)  # before the runs
        wall0 = time.perf_counter()
        with Compute(args.scheduler, workers=args.workers) as compute:
            started = time.perf_counter() - wall0
            address, threads = compute.address, compute.worker_threads()
            rows = run_campaign(compute, work)
        wall = time.perf_counter() - wall0
    except (PpcError, ValueError, ComputeError) as exc:
        print(f"ppc-campaign: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # (it was writable before the runs) the rows are not lost
        print(f"ppc-campaign: error: --out {out}: {exc}; the rows:\n{json.dumps(rows)}",
              file=sys.stderr)
        return 2
    document = campaign_document(spec, presets, paths, rows)
    (out / JSON_NAME).write_text(json.dumps(document, indent=1) + "\n")
    figures = write_figures(document, out)
    print(summary_table(document))
    print(f"drawn: {', '.join(spec.drawn()) or 'nothing (every factor fixed)'}; success (ok) = "
          f"the funnel held at every sample, no joint speed or torque rate went beyond "
          f"the limit the sim watches, and no command beyond a joint's URDF effort limit "
          f"(the actuator saturates it; ppc-check fails it)")
    print(f"{len(work)} runs on {threads} worker thread(s) at {address}: {wall:.1f} s wall "
          f"({started:.1f} s to start or reach the cluster), {len(work) / wall:.2f} runs/s")
    print(f"wrote {out / JSON_NAME}, " + ", ".join(str(p) for p in figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
