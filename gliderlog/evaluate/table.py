"""evaluation.json as a table: methods as rows, per deployment and in total (Markdown, aligned,
so that the same text reads in a terminal and pastes into the README)."""

from __future__ import annotations

__all__ = ["render"]

_COLUMNS = ["deployment", "method", "fixes", "RMS m", "median m", "p95 m", "RMS / linear", "≤1σ", "≤2σ",
            "track RMS m", "track p95 m", "current RMS cm/s"]


def _f(x, digits=1) -> str:
    return "n/a" if x is None else f"{x:.{digits}f}"


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.0f} %"


def _rows(name: str, figures: dict, methods: list[str]) -> list[list[str]]:
    ref = figures.get("linear", {}).get("withheld", {}).get("rms_m")
    rows = []
    for m in methods:
        w = figures[m]["withheld"]
        t = figures[m].get("truth") or {}
        ratio = w["rms_m"] / ref if ref and w["rms_m"] is not None else None
        fixes = str(w["n"]) + (f" (+{w['unpositioned']} without position)" if w["unpositioned"] else "")
        rows.append([name, m, fixes, _f(w["rms_m"]), _f(w["median_m"]), _f(w["p95_m"]),
                     _f(ratio, 2) if "linear" in methods else "n/a", _pct(w["within_1sigma"]), _pct(w["within_2sigma"]),
                     _f(t.get("track_rms_m")), _f(t.get("track_p95_m")), _f(t.get("current_rms_cmps"), 2)])
    return rows


def render(report: dict) -> str:
    """The table of an evaluation report, then one line per deployment skipped or failed."""
    methods = report["methods"]
    rows = []
    for d in report["deployments"]:
        if "methods" in d:
            rows += _rows(d["deployment"], d["methods"], methods)
    total = report["total"]
    if len(total["deployments"]) > 1:
        rows += _rows(f"total ({len(total['deployments'])} deployments)", total["methods"], methods)
    has_truth = any(r[-1] != "n/a" or r[-3] != "n/a" for r in rows)
    cols = _COLUMNS if has_truth else _COLUMNS[:-3]  # truth columns only when some deployment is simulated
    rows = [r[: len(cols)] for r in rows]
    widths = [max(len(c), *(len(r[i]) for r in rows)) if rows else len(c) for i, c in enumerate(cols)]
    right = [i >= 2 for i in range(len(cols))]  # numbers right-aligned

    def line(cells):
        return "| " + " | ".join(c.rjust(w) if r else c.ljust(w) for c, w, r in zip(cells, widths, right)) + " |"

    out = [f"one surfacing in {report['every']} withheld ({report['every']} rotations); "
           "error at the withheld fixes (first valid fix of a surfacing not scored)",
           line(cols), "|" + "|".join(("-" * (w + 1) + ":") if r else ("-" * (w + 2)) for w, r in zip(widths, right)) + "|"]
    out += [line(r) for r in rows]
    for d in report["deployments"]:
        if d.get("every", report["every"]) < report["every"]:
            out.append(f"note {d['deployment']}: {d['every']} surfacings with a valid fix, fewer than --every "
                       f"{report['every']}: {d['every']} rotations, each withholding one")
        if d.get("warnings"):
            rotations = len({w.split(",", 1)[0] for w in d["warnings"]})  # "rotation r, method: ..."
            out.append(f"note {d['deployment']}: in {rotations} rotation(s), {len(d['warnings'])} method run(s) "
                       "found fewer surfacings than the full run (evaluation.json: warnings)")
        if "skipped" in d:
            out.append(f"skipped {d['deployment']}: {d['skipped']}")
        elif "error" in d:
            out.append(f"FAILED {d['deployment']}: {d['error']}")
    return "\n".join(out)
