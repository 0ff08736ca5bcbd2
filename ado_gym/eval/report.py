"""``ado-gym report OUT``: one markdown page from what compare, adapt and sweep wrote.

It looks under OUT (recursively) for ``compare.md``, ``adapt.md`` and
``sweep.json`` and links every figure next to them, so the page can be read on
GitHub or in any markdown viewer beside the files. Beside each compare table go its
statistics (``eval.stats``: IQM, probability of improvement, performance profiles): read
from ``stats.md`` when compare wrote it, else computed from the folder's episode logs
and written there (runs recorded before compare wrote statistics). Nothing else is
recomputed.
"""

from __future__ import annotations

import glob
import os

from ado_gym.io import atomic_write_text

SECTIONS = (
    (
        "compare.md",
        "Table I analogue: every selector",
        ("bars.png", "scatter.png", "trajectories.jpg"),
    ),
    ("adapt.md", "Table II analogue: adaptation on the hard stretch", ()),
    ("sweep.json", "Table III / Fig. 4a analogue: offline parameter sweep", ("pareto.png",)),
)


def describe_sweep(doc: dict) -> str:
    """Markdown summary of a ``sweep.json``: endpoints, oracle, knee per mode, operating point."""
    lines = [
        "| policy | error e | inference ms/cycle | alpha | beta | gamma | front points |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    modes = doc["modes"]
    first = next(iter(modes.values()))
    for name, ep in first["endpoints"].items():
        lines.append(f"| {name} alone | {ep['error']:.3f} | {ep['inference_ms']:.1f} | | | | |")
    o = first["oracle"]
    lines.append(f"| oracle (hindsight) | {o['error']:.3f} | {o['inference_ms']:.1f} | | | | |")
    for mode, m in modes.items():
        k = m["knee"]
        lines.append(
            f"| {mode} knee | {k['error']:.3f} | {k['inference_ms']:.1f} | "
            f"{k['alpha']:g} | {k['beta']:g} | {k['gamma']:g} | {len(m['front'])} |"
        )
    op = doc["operating_point"]
    lines += [
        "",
        f"{first['configs']:,} configurations per mode over {first['steps']} steps "
        f"of {first['logs']} logs. Operating point ({doc.get('operating_rule', '')}): "
        f"{op['mode']}, alpha {op['alpha']:g}, beta {op['beta']:g}, gamma "
        f"{op['gamma']:g} -> error {op['error']:.3f}, {op['inference_ms']:.1f} ms/cycle.",
    ]
    return "\n".join(lines)


def _sweep_section(path: str) -> str:
    from ado_gym.artifacts import read_json

    data = read_json(path, "sweep file", "rerun `ado-gym sweep`")  # bounded size and depth
    try:
        return describe_sweep(data)
    except (KeyError, TypeError, StopIteration, AttributeError, IndexError) as exc:
        raise ValueError(f"{path} is not a sweep.json of `ado-gym sweep` ({exc})") from exc


def _stats_section(folder: str, rel: str) -> list[str]:
    """The markdown lines of a compare folder's statistics (computed from its logs when
    ``stats.md`` is missing); none when it has neither."""
    from ado_gym.eval.logs import require_metrics
    from ado_gym.eval.stats import metas_of_run, write_stats

    path = os.path.join(folder, "stats.md")
    if not os.path.exists(path):
        if not os.path.isdir(os.path.join(folder, "logs")):
            return []
        metas, env_id = metas_of_run(folder)
        require_metrics((m for group in metas.values() for m in group), folder)
        write_stats(metas, folder, env_id)
    with open(path) as fh:
        body = fh.read().split("\n", 1)[1].strip()  # its title line is the section's
    link = "performance_profile.png" if rel == "." else f"{rel}/performance_profile.png"
    return ["", "### Statistics (rliable)", "", body, "", f"![performance profiles]({link})"]


def build_report(out: str) -> str:
    """The report's markdown (also written to ``OUT/report.md``)."""
    if not os.path.isdir(out):
        raise ValueError(f"{out} is not a folder; run `ado-gym compare --out {out}` first")
    parts = [f"# ado-gym report: {os.path.basename(os.path.abspath(out))}", ""]
    found = 0
    for name, title, figures in SECTIONS:
        for path in sorted(glob.glob(os.path.join(out, "**", name), recursive=True)):
            if "logs" in os.path.relpath(path, out).split(os.sep):
                continue
            found += 1
            folder = os.path.dirname(path)
            rel = os.path.relpath(folder, out)
            parts += [f"## {title}" + ("" if rel == "." else f" (`{rel}`)"), ""]
            if name.endswith(".md"):
                with open(path) as fh:
                    parts.append(fh.read().strip())
                if name == "compare.md":
                    parts += _stats_section(folder, rel)
            else:
                parts.append(_sweep_section(path))
            parts.append("")
            for fig in figures:
                if os.path.exists(os.path.join(folder, fig)):
                    link = fig if rel == "." else f"{rel}/{fig}"
                    parts += [f"![{fig}]({link})", ""]
    if not found:
        raise ValueError(
            f"nothing to report in {out}: run `ado-gym compare --out {out}` "
            "(and adapt / sweep with outputs under it) first"
        )
    text = "\n".join(parts).rstrip() + "\n"
    atomic_write_text(os.path.join(out, "report.md"), text)
    return text
