"""Tables and figures of a study report (``study.json``), and the generated section of ``docs/study.md``.

- :func:`study_tables`: Markdown tables, mean ± spread (sample std over the seeds): the ranges beside the
  paper's table of dynamic depth ranges, the depth and cloud metrics, time and memory, and each claim's
  difference with its standard error;
- :func:`write_figures`: range-length histograms and coverage-versus-length curves (PNG, matplotlib);
- :func:`update_doc`: replaces the text between ``<!-- study:begin -->`` and ``<!-- study:end -->`` of a
  Markdown file with the tables.

``python -m mvsblocks.apps.study.report STUDY_JSON [--figures DIR] [--doc FILE]`` does all three.

Example:
    >>> format_stat({"mean": 0.84351, "std": 0.0123, "n": 3}, 100, 1)
    '84.4 ± 1.2'
    >>> format_stat({"mean": None, "std": None, "n": 0})
    'n/a'
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Optional

from mvsblocks.apps.study.aggregate import LENGTH_BINS, coverage_at_length, difference, mean_spread

__all__ = ["PAPER", "format_stat", "study_tables", "update_doc", "write_figures"]

#: DDR-Net's table of dynamic depth ranges (DTU test set, 1152×864): mean range length (mm) and coverage
#: at stages 2 and 3; Δ0 = 2.5 mm × 1.06 there, so the lengths in Δ0 are the mm values / 2.65.
PAPER = {
    name: dict(zip(("stage2_length", "stage2_coverage", "stage3_length", "stage3_coverage"), values))
    for name, values in {
        "fixed": (169.72, 0.9532, 21.09, 0.8441),  # CasMVSNet
        "variance": (29.46, 0.8507, 10.10, 0.7310),  # UCSNet
        "rem": (145.96, 0.9490, 20.91, 0.8391),  # Ours (REM)
        "rem-clamp": (139.46, 0.9317, 19.24, 0.8435),  # Ours (REM+Loss)
    }.items()
}
PAPER_DELTA0 = 2.65
_BEGIN, _END = "<!-- study:begin -->", "<!-- study:end -->"


def format_stat(stat: Mapping[str, Any], scale: float = 1.0, digits: int = 3) -> str:
    """``mean ± std`` of a :func:`~mvsblocks.apps.study.mean_spread` dict, scaled; ``n/a`` without values."""
    if not stat.get("n") or stat.get("mean") is None:
        return "n/a"
    return f"{stat['mean'] * scale:.{digits}f} ± {stat['std'] * scale:.{digits}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def _range_table(report: Mapping[str, Any]) -> str:
    header = ["variant", "stage-2 length (Δ0)", "stage-2 coverage (%)", "stage-3 length (Δ0)", "stage-3 coverage (%)"]
    header += ["stage-3 length (scene units)", "paper: stage 2 (Δ0, %)", "paper: stage 3 (Δ0, %)"]
    rows = []
    for name, variant in report["variants"].items():
        s, paper = variant["summary"], PAPER.get(name)
        row = [variant["label"], format_stat(s["stage2_length_d0"], 1, 1), format_stat(s["stage2_coverage"], 100, 1)]
        row += [format_stat(s["stage3_length_d0"], 1, 2), format_stat(s["stage3_coverage"], 100, 1)]
        row.append(format_stat(s["stage3_length"], 1, 1))
        for stage in ("stage2", "stage3"):
            if paper is None:
                row.append("—")
                continue
            length, coverage = paper[f"{stage}_length"] / PAPER_DELTA0, paper[f"{stage}_coverage"] * 100
            row.append(f"{length:.1f}, {coverage:.1f}")
        rows.append(row)
    return _table(header, rows)


def _quality_table(report: Mapping[str, Any]) -> str:
    header = ["variant", "MAE (scene units)", "MAE (% of depth)", "within τ (%)", "accuracy", "completeness"]
    header += ["fused points", "inference (s)", "peak memory (MiB)", "training (s)"]
    rows = []
    for name, variant in report["variants"].items():
        s, timing = variant["summary"], report.get("timing", {}).get(name, {})
        row = [variant["label"], format_stat(s["mae"], 1, 1), format_stat(s["relative_mae"], 100, 1)]
        row.append(format_stat(s["within_tau"], 100, 1))
        for key in ("accuracy", "completeness"):
            row.append(format_stat(s[key], 1, 2) if key in s else "n/a")
        row.append(format_stat(s["fused_points"], 1, 0) if "fused_points" in s else "n/a")
        row.append(f"{timing['time_s']:.3f}" if "time_s" in timing else "n/a")
        row.append(f"{timing['peak_mib']:.0f}" if "peak_mib" in timing else "n/a")
        row.append(format_stat(s["train_s"], 1, 0))
        rows.append(row)
    return _table(header, rows)


#: (claim, variant a, variant b, metric, unit scale, digits): the differences the discussion rests on
CLAIMS = (
    ("REM's stage-3 range is shorter than the fixed one", "rem", "fixed", "stage3_length_d0", 1, 2),
    ("... at about the same stage-3 coverage", "rem", "fixed", "stage3_coverage", 100, 1),
    ("REM + clamp's stage-3 range is shorter than the fixed one", "rem-clamp", "fixed", "stage3_length_d0", 1, 2),
    ("... at about the same stage-3 coverage", "rem-clamp", "fixed", "stage3_coverage", 100, 1),
    ("the variance range is shorter than the fixed one", "variance", "fixed", "stage3_length_d0", 1, 2),
    ("... and misses the truth more often", "variance", "fixed", "stage3_coverage", 100, 1),
    ("the clamp loss shortens REM's stage-3 range", "rem-clamp", "rem", "stage3_length_d0", 1, 2),
    ("... and its stage-2 range", "rem-clamp", "rem", "stage2_length_d0", 1, 1),
    ("the soft clamp shortens it further", "rem-soft", "rem-clamp", "stage3_length_d0", 1, 2),
    ("depth MAE, REM + clamp vs fixed", "rem-clamp", "fixed", "relative_mae", 100, 2),
    ("within τ, REM + clamp vs fixed", "rem-clamp", "fixed", "within_tau", 100, 1),
    ("completeness, REM + clamp vs fixed", "rem-clamp", "fixed", "completeness", 1, 2),
)


def claim_rows(report: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Each :data:`CLAIMS` entry whose two variants were run: the difference ``a − b`` and its verdict."""
    rows = []
    variants = report["variants"]
    for claim, a, b, metric, scale, digits in CLAIMS:
        if a not in variants or b not in variants or metric not in variants[a]["summary"]:
            continue
        result = difference(variants[a]["summary"][metric], variants[b]["summary"][metric])
        rows.append({"claim": claim, "a": a, "b": b, "metric": metric, "scale": scale, "digits": digits, **result})
    return rows


def equal_length_rows(report: Mapping[str, Any], reference: str = "fixed") -> list[dict[str, Any]]:
    """Each variant's stage-2/3 coverage against ``reference``'s ranges scaled to the variant's mean length.

    For every run of ``reference`` its coverage curve is read at the variant's mean length
    (:func:`~mvsblocks.apps.study.aggregate.coverage_at_length`); the difference of the variant's coverages and
    those is the gain at equal length (positive: better-placed ranges), with its Welch standard error.
    """
    variants, rows = report["variants"], []
    if reference not in variants:
        return rows
    for name, variant in variants.items():
        if name == reference:
            continue
        for stage in ("stage2", "stage3"):
            length = variant["summary"][f"{stage}_length_d0"]["mean"]
            ref_runs = variants[reference]["runs"]
            at_length = [coverage_at_length(r["metrics"][f"{stage}_curve"], length) for r in ref_runs]
            own = [r["metrics"][f"{stage}_coverage"] for r in variant["runs"]]
            result = difference(mean_spread(own), mean_spread(at_length))
            claim = f"{stage} coverage at equal length: {name} vs {reference} scaled to {length:.2f} Δ0"
            rows.append({"claim": claim, "a": name, "b": reference, "metric": f"{stage}_coverage", **result})
    for row in rows:
        row.update(scale=100, digits=1)
    return rows


def _claims_table(report: Mapping[str, Any]) -> str:
    rows = []
    for row in claim_rows(report) + equal_length_rows(report):
        if row["delta"] is None:
            shown = "n/a"
        else:
            shown = f"{row['delta'] * row['scale']:+.{row['digits']}f} ± {row['se'] * row['scale']:.{row['digits']}f}"
        verdict = "yes" if row["exceeds"] else "no"
        rows.append([row["claim"], f"{row['a']} − {row['b']}", row["metric"], shown, verdict])
    return _table(["claim", "difference", "metric", "a − b ± SE", "beyond 2 SE"], rows)


def study_tables(report: Mapping[str, Any]) -> str:
    """The Markdown tables of a study report (see the module)."""
    config, durations = report["config"], report["duration_s"]
    budget = (
        f"{len(config['seeds'])} seeds × {config['steps']} steps (batch {config['batch_size']}, "
        f"{config['height']}×{config['width']}, V = {config['views']}) per variant; "
        f"{report['scenes']} evaluation scenes at {config['eval_height']}×{config['eval_width']}; "
        f"training {durations['train'] / 60:.1f} min and evaluation {durations['eval'] / 60:.1f} min in all, "
        f"on {report['device']}."
    )
    parts = [
        f"Command: `{report['command']}`\n\n{budget}",
        "Ranges (mean ± std over the seeds):\n\n" + _range_table(report),
        "Depth, cloud, time and memory:\n\n" + _quality_table(report),
        "Differences (Welch standard error over the seeds):\n\n" + _claims_table(report),
    ]
    return "\n\n".join(parts) + "\n"


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as error:  # pragma: no cover - matplotlib is in the cli and dev extras
        raise ImportError("the study's figures need matplotlib: pip install 'mvsblocks[cli]'") from error
    return plt


def write_figures(report: Mapping[str, Any], folder: Path) -> list[Path]:
    """``range_histograms.png`` and ``coverage_curves.png`` (stages 2 and 3, every variant) in ``folder``."""
    plt = _pyplot()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    centres = [(lo * hi) ** 0.5 for lo, hi in zip(LENGTH_BINS[:-1], LENGTH_BINS[1:])]
    widths = [hi - lo for lo, hi in zip(LENGTH_BINS[:-1], LENGTH_BINS[1:])]
    paths = []
    for name, draw in (("range_histograms.png", "histogram"), ("coverage_curves.png", "curve")):
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
        for ax, stage in zip(axes, ("stage2", "stage3")):
            for variant in report["variants"].values():
                summary = variant["summary"]
                if draw == "histogram":
                    density = [share / width for share, width in zip(summary[f"{stage}_histogram"], widths)]
                    ax.step(centres, density, where="mid", label=variant["label"])
                    ax.set_xlabel("range length (Δ0)")
                    ax.set_ylabel("share of pixels per Δ0")
                    ax.set_yscale("log")
                else:
                    curve = summary[f"{stage}_curve"]
                    ax.plot(curve["length"], [100 * c for c in curve["coverage"]], marker=".", label=variant["label"])
                    mark = curve["factor"].index(1.0)
                    ax.plot(curve["length"][mark], 100 * curve["coverage"][mark], "k+", markersize=10)
                    ax.set_xlabel("mean range length (Δ0), ranges scaled about their centres")
                    ax.set_ylabel("coverage (%)")
            ax.set_xscale("log")
            if draw == "histogram":  # the bins some variant fills, with a margin
                filled = [
                    i
                    for v in report["variants"].values()
                    for i, h in enumerate(v["summary"][f"{stage}_histogram"])
                    if h
                ]
                if filled:
                    ax.set_xlim(LENGTH_BINS[min(filled)] / 1.5, LENGTH_BINS[max(filled) + 1] * 1.5)
            ax.set_title(f"{stage}: {'range lengths' if draw == 'histogram' else 'coverage vs length (+: as sampled)'}")
            ax.grid(alpha=0.3)
        axes[1].legend(fontsize=8)
        fig.savefig(folder / name, dpi=110)
        plt.close(fig)
        paths.append(folder / name)
    return paths


def update_doc(report: Mapping[str, Any], doc: Path) -> None:
    """Replace the generated section of ``doc`` (between the study markers) with :func:`study_tables`.

    Raises:
        ValueError: ``doc`` lacks the markers.
    """
    text = Path(doc).read_text(encoding="utf-8")
    if _BEGIN not in text or _END not in text:
        raise ValueError(f"`doc` {doc} has no {_BEGIN} ... {_END} section to replace")
    head, rest = text.split(_BEGIN, 1)
    _, tail = rest.split(_END, 1)
    Path(doc).write_text(f"{head}{_BEGIN}\n\n{study_tables(report)}\n{_END}{tail}", encoding="utf-8")


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``python -m mvsblocks.apps.study.report STUDY_JSON [--figures DIR] [--doc FILE]``: print or write them."""
    parser = argparse.ArgumentParser(prog="python -m mvsblocks.apps.study.report", description=main.__doc__)
    parser.add_argument("report", help="a study.json")
    parser.add_argument("--figures", help="folder for the PNG figures")
    parser.add_argument("--doc", help="a Markdown file whose study section is replaced")
    args = parser.parse_args(argv)
    report = json.loads(Path(args.report).read_text())
    if args.figures:
        write_figures(report, Path(args.figures))
    if args.doc:
        update_doc(report, Path(args.doc))
    else:
        print(study_tables(report))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
