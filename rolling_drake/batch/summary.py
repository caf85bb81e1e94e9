"""A study's summary: DIR/summary.json, DIR/summary.md (success rate and the median / mean /
max of each metric over the finished jobs, overall and grouped by the study's `group_by` axes)
and PNG plots (a histogram of each numeric metric; the success rate against each axis of
listed values)."""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

from rolling_drake.workflows.output import write_json_atomic

PLOT_DIR = "plots"


def label(value) -> str:
    """An axis value as a table label (mappings and lists as compact JSON)."""
    if isinstance(value, dict | list):
        return json.dumps(value, separators=(",", ":"), sort_keys=True)
    return str(value)


def metric_stats(records: list[dict], name: str) -> dict | None:
    values = [r["metrics"].get(name) for r in records if r["state"] == "finished"]
    values = [float(v) for v in values if isinstance(v, int | float) and math.isfinite(v)]
    if not values:
        return None
    return {
        "count": len(values),
        "median": statistics.median(values),
        "mean": statistics.fmean(values),
        "max": max(values),
        "min": min(values),
    }


def block(records: list[dict], metrics: list[str]) -> dict:
    """The table row of a set of records."""
    n = len(records)
    finished = [r for r in records if r["state"] == "finished"]
    statuses: dict[str, int] = {}
    for r in records:
        statuses[r["status"] or r["state"]] = statuses.get(r["status"] or r["state"], 0) + 1
    return {
        "jobs": n,
        "finished": len(finished),
        "failed": n - len(finished),
        "success_rate": sum(bool(r.get("success")) for r in records) / n if n else None,
        "statuses": statuses,
        "metrics": {
            m: metric_stats(records, m)
            for m in [*metrics, "wall_time_s", "cpu_time_s"]
            if m != "success"
        },  # fmt: skip
    }


def summarize(study, records: list[dict]) -> dict:
    metrics = study.metrics
    out = {"study": study.name, "command": study.command, "group_by": list(study.summary.group_by)}
    out |= block(records, metrics)
    groups = {}
    for r in records:
        key = tuple(label(r["axes"].get(g)) for g in study.summary.group_by)
        groups.setdefault(key, []).append(r)
    out["groups"] = [
        {"group": dict(zip(study.summary.group_by, key, strict=True)), **block(rs, metrics)}
        for key, rs in groups.items()
    ] if study.summary.group_by else []  # fmt: skip
    errors = {}
    for r in records:
        if r.get("error"):
            errors[r["error"]] = errors.get(r["error"], 0) + 1
    out["errors"] = errors
    return out


def _markdown(summary: dict, plots: list[str]) -> str:
    names = [m for m, s in summary["metrics"].items() if s is not None]
    lines = [
        f"# Study {summary['study']} ({summary['command']})",
        "",
        f"{summary['finished']}/{summary['jobs']} jobs finished, {summary['failed']} failed; "
        f"success rate {_pct(summary['success_rate'])}; statuses {summary['statuses']}",
        "",
    ]
    rows = summary["groups"] or [{"group": {}, **summary}]
    keys = summary["group_by"]
    head = [*keys, "jobs", "success", *(f"{m} median / mean / max" for m in names)]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        cells = [row["group"].get(k, "") for k in keys]
        cells += [str(row["jobs"]), _pct(row["success_rate"])]
        for m in names:
            s = row["metrics"].get(m)
            cells.append(f"{s['median']:.3g} / {s['mean']:.3g} / {s['max']:.3g}" if s else "-")
        lines.append("| " + " | ".join(cells) + " |")
    if summary["errors"]:
        lines += ["", "Errors:"] + [f"- {n} x {e}" for e, n in summary["errors"].items()]
    if plots:
        lines += ["", *(f"![{p}]({p})" for p in plots)]
    return "\n".join(lines) + "\n"


def _pct(rate) -> str:
    return "-" if rate is None else f"{100 * rate:.0f} %"


def write_plots(directory: Path, study, records: list[dict]) -> list[str]:
    """plots/hist_<metric>.png for each numeric metric, plots/success_vs_<axis>.png for each
    listed-values axis; returns the files written (relative to directory)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    (directory / PLOT_DIR).mkdir(exist_ok=True)
    finished = [r for r in records if r["state"] == "finished"]
    written = []
    for m in [*study.metrics, "wall_time_s"]:
        values = [r["metrics"].get(m) for r in finished]
        values = [v for v in values if isinstance(v, int | float) and not isinstance(v, bool)]
        values = [v for v in values if math.isfinite(v)]
        if m == "success" or not values:
            continue
        fig = Figure(figsize=(5, 3.2))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        ax.hist(values, bins=min(30, max(5, len(values) // 3)))
        ax.set(xlabel=m, ylabel="jobs", title=f"{study.name}: {m} ({len(values)} jobs)")
        fig.tight_layout()
        name = f"{PLOT_DIR}/hist_{m}.png"
        fig.savefig(directory / name, dpi=90)
        written.append(name)
    for axis in study.axes:
        if axis.generator is not None or len(axis.values) < 2:
            continue
        labels = [label(v) for v in axis.values]
        rates = []
        for lab in labels:
            rs = [r for r in records if label(r["axes"].get(axis.name)) == lab]
            rates.append(100 * sum(bool(r.get("success")) for r in rs) / len(rs) if rs else 0)
        fig = Figure(figsize=(5, 3.2))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        ax.bar(range(len(labels)), rates)
        ax.set_xticks(range(len(labels)), [lab[:18] for lab in labels], rotation=20)
        ax.set(ylabel="success [%]", ylim=(0, 105), title=f"{study.name}: success vs {axis.name}")
        fig.tight_layout()
        name = f"{PLOT_DIR}/success_vs_{axis.name.replace('.', '_')}.png"
        fig.savefig(directory / name, dpi=90)
        written.append(name)
    return written


def write_summary(directory, study, jobs, records: list[dict], plots: bool = True) -> dict:
    """Writes summary.json, summary.md and the plots; returns the summary."""
    directory = Path(directory)
    summary = summarize(study, records)
    names = write_plots(directory, study, records) if plots else []
    summary["plots"] = names
    write_json_atomic(directory / "summary.json", summary)
    (directory / "summary.md").write_text(_markdown(summary, names))
    return summary
