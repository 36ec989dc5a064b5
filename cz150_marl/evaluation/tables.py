"""Result tables (paper Table IV and aggregates), each written as CSV, Markdown and LaTeX.

All tables are computed from the raw per-trial rows (``trials.csv``), so any of them can be
recomputed later (:func:`read_trials`). Every statistic pools *all* trials of a controller,
failed ones included (their MPE / MaxPE cover the steps flown; the failure rate is reported
beside them).

* ``per_policy``: one row per controller and condition: method, N_iter, seed, mean MPE, mean
  MaxPE, mean control effort (the paper's Table IV layout) + failure rate.
* ``per_method``: one row per method group (method, N_iter) and condition, pooled over seeds:
  mean, std, median and 95th percentile of MPE and MaxPE, mean effort, failure rate and the
  mean saturation share per channel (percent of steps).
* ``rl_vs_uic``: RL method groups against the baselines, one row per group, columns per
  condition (mean MPE, MaxPE, effort, failure rate, worst channel's mean saturation).

CSV holds full precision; Markdown and LaTeX (booktabs) are rounded to ``digits``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cz150_marl.envs.core import END_CAUSES
from cz150_marl.evaluation.metrics import CHANNELS

__all__ = ["Column", "Table", "write_trials", "read_trials", "per_policy_table",
           "per_method_table", "failure_causes_table", "rl_vs_uic_table", "read_csv_table",
           "read_markdown_table", "stats"]

#: Raw-results columns that are not floats.
_INT_COLS = {"trial", "trial_seed", "pattern", "delay", "nominal_steps", "steps", "failed"}
_STR_COLS = {"controller", "method", "group", "kind", "condition", "adversary", "run_dir",
             "n_iter", "run_seed", "end"}


@dataclass
class Column:
    """A table column: row key, header text, format ("s" text, "d" int, "f" float, "%"
    percent), and optional LaTeX header.
    """

    key: str
    header: str
    fmt: str = "f"
    latex: str | None = None


@dataclass
class Table:
    """Rows (dicts) with typed columns; writes CSV / Markdown / LaTeX."""

    name: str
    caption: str
    columns: list[Column]
    rows: list[dict[str, Any]] = field(default_factory=list)
    digits: int = 3
    notes: list[str] = field(default_factory=list)

    def _cell(self, col: Column, value: Any, latex: bool = False) -> str:
        if value is None or value == "":
            return "--" if latex else ""
        if col.fmt == "s":
            text = str(value)
            return _tex_escape(text) if latex else text.replace("|", "/")
        if col.fmt == "d":
            return str(int(value))
        v = float(value)
        if not math.isfinite(v):
            return "--" if latex else "nan"
        if col.fmt == "%":
            return f"{100.0 * v:.{self.digits}f}"
        return f"{v:.{self.digits}f}"

    def write_csv(self, path: Path) -> None:
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow([c.key for c in self.columns])
            for r in self.rows:
                w.writerow([_csv_value(r.get(c.key)) for c in self.columns])

    def markdown(self) -> str:
        head = [c.header + (" (%)" if c.fmt == "%" else "") for c in self.columns]
        align = [":--" if c.fmt == "s" else "--:" for c in self.columns]
        lines = [f"**{self.caption}**", "", "| " + " | ".join(head) + " |",
                 "| " + " | ".join(align) + " |"]
        for r in self.rows:
            lines.append("| " + " | ".join(self._cell(c, r.get(c.key)) for c in self.columns)
                         + " |")
        lines += [""] + [f"{n}" for n in self.notes]
        return "\n".join(lines).rstrip() + "\n"

    def latex(self) -> str:
        spec = "".join("l" if c.fmt == "s" else "r" for c in self.columns)
        head = [c.latex or (_tex_escape(c.header) + (r" (\%)" if c.fmt == "%" else ""))
                for c in self.columns]
        lines = [r"\begin{table}[ht]", r"\centering",
                 rf"\caption{{{_tex_escape(self.caption)}}}",
                 rf"\label{{table:eval_{self.name}}}", rf"\begin{{tabular}}{{@{{}}{spec}@{{}}}}",
                 r"\toprule", " & ".join(head) + r" \\", r"\midrule"]
        for r in self.rows:
            lines.append(" & ".join(self._cell(c, r.get(c.key), latex=True)
                                    for c in self.columns) + r" \\")
        lines += [r"\bottomrule", r"\end{tabular}"]
        for n in self.notes:
            lines.append(rf"\par\footnotesize {_tex_escape(n)}")
        lines.append(r"\end{table}")
        return "\n".join(lines) + "\n"

    def write(self, folder: Path) -> list[Path]:
        """Write ``<name>.csv``, ``<name>.md`` and ``<name>.tex`` into folder."""
        folder.mkdir(parents=True, exist_ok=True)
        paths = [folder / f"{self.name}.{e}" for e in ("csv", "md", "tex")]
        self.write_csv(paths[0])
        paths[1].write_text(self.markdown())
        paths[2].write_text(self.latex())
        return paths


def _tex_escape(text: str) -> str:
    out = str(text)
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"),
                 ("#", r"\#"), ("$", r"\$"), ("{", r"\{"), ("}", r"\}")):
        out = out.replace(a, b)
    return out


def _csv_value(v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, np.integer):
        return int(v)
    return "" if v is None else v


# ---------------------------------------------------------------------------- raw results
def write_trials(path: Path, rows: Sequence[dict[str, Any]], columns: Sequence[str]) -> None:
    """Write the raw per-trial rows (full float precision)."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for r in rows:
            w.writerow([_csv_value(r.get(c)) for c in columns])


def read_trials(path: str | Path) -> list[dict[str, Any]]:
    """Read ``trials.csv`` back with typed values."""
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row: dict[str, Any] = {}
            for k, v in r.items():
                if k in _STR_COLS:
                    row[k] = v
                elif k in _INT_COLS:
                    row[k] = int(float(v))
                else:
                    row[k] = float(v) if v != "" else float("nan")
            out.append(row)
    return out


def read_csv_table(path: str | Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def read_markdown_table(path: str | Path) -> list[dict[str, str]]:
    """Parse the first pipe table of a Markdown file into dicts keyed by header."""
    lines = [ln.strip() for ln in Path(path).read_text().splitlines() if ln.strip().startswith("|")]
    if len(lines) < 2:
        return []
    split = [[c.strip() for c in ln.strip("|").split("|")] for ln in lines]
    head = split[0]
    return [dict(zip(head, r, strict=False)) for r in split[2:]]


# ------------------------------------------------------------------------------ statistics
def stats(values: Iterable[float]) -> dict[str, float]:
    """mean, std (sample), median and 95th percentile of finite values (nan if none)."""
    v = np.asarray([x for x in values if math.isfinite(x)], dtype=np.float64)
    if v.size == 0:
        return {"mean": math.nan, "std": math.nan, "median": math.nan, "p95": math.nan}
    return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "median": float(np.median(v)), "p95": float(np.percentile(v, 95))}


def _group(rows: Sequence[dict[str, Any]], keys: Sequence[str]) -> dict[tuple, list[dict]]:
    out: dict[tuple, list[dict]] = {}
    for r in rows:
        out.setdefault(tuple(r[k] for k in keys), []).append(r)
    return out


def _mean(rows: Sequence[dict[str, Any]], key: str) -> float:
    return stats(float(r[key]) for r in rows)["mean"]


def per_policy_table(rows: Sequence[dict[str, Any]], conditions: Sequence[str],
                     notes: Sequence[str] = ()) -> Table:
    """Table IV layout: one row per controller and condition (means over its trials)."""
    cols = [Column("method", "Method", "s"), Column("n_iter", "N_iter", "s", r"$N_\mathrm{iter}$"),
            Column("seed", "Seed", "s"), Column("controller", "Controller", "s"),
            Column("condition", "Condition", "s"), Column("trials", "Trials", "d"),
            Column("mpe", "MPE (m)"), Column("maxpe", "MaxPE (m)"),
            Column("effort", "Control effort"), Column("failure_rate", "Failed", "%")]
    t = Table("per_policy", "Mean metrics per policy (Table IV layout)", cols,
              notes=list(notes))
    order = {c: i for i, c in enumerate(conditions)}
    groups = _group(rows, ("controller", "condition"))
    first = {}
    for r in rows:
        first.setdefault(r["controller"], len(first))
    for (name, cond), rs in sorted(groups.items(), key=lambda kv: (first[kv[0][0]],
                                                                    order.get(kv[0][1], 99))):
        r0 = rs[0]
        t.rows.append({"method": r0["method"], "n_iter": r0["n_iter"], "seed": r0["run_seed"],
                       "controller": name, "condition": cond, "trials": len(rs),
                       "mpe": _mean(rs, "mpe"), "maxpe": _mean(rs, "maxpe"),
                       "effort": _mean(rs, "effort"), "failure_rate": _mean(rs, "failed")})
    return t


def _group_order(rows: Sequence[dict[str, Any]]) -> dict[str, int]:
    order: dict[str, int] = {}
    for r in rows:
        order.setdefault(r["group"], len(order))
    return order


def _method_groups(rows: Sequence[dict[str, Any]], conditions: Sequence[str]
                   ) -> list[tuple[tuple[Any, Any], list[dict]]]:
    """The rows grouped by (method group, condition): groups in first-seen order, conditions
    in the order given.
    """
    gorder, corder = _group_order(rows), {c: i for i, c in enumerate(conditions)}
    return sorted(_group(rows, ("group", "condition")).items(),
                  key=lambda kv: (gorder[kv[0][0]], corder.get(kv[0][1], 99)))


def per_method_table(rows: Sequence[dict[str, Any]], conditions: Sequence[str],
                     notes: Sequence[str] = ()) -> Table:
    """Per method group (method, N_iter) and condition, pooled over seeds and trials."""
    cols = [Column("group", "Method", "s"), Column("condition", "Condition", "s"),
            Column("policies", "Policies", "d"), Column("trials", "Trials", "d")]
    for m, label in (("mpe", "MPE"), ("maxpe", "MaxPE")):
        for s in ("mean", "std", "median", "p95"):
            cols.append(Column(f"{m}_{s}", f"{label} {s}"))
    cols += [Column("effort_mean", "Effort mean"), Column("failure_rate", "Failed", "%")]
    cols += [Column(f"sat_{c}", f"Sat {c}", "%") for c in CHANNELS]
    t = Table("per_method", "Aggregate metrics per method (pooled over seeds)", cols,
              notes=list(notes))
    for (g, cond), rs in _method_groups(rows, conditions):
        row: dict[str, Any] = {"group": g, "condition": cond,
                               "policies": len({r["controller"] for r in rs}), "trials": len(rs)}
        for m in ("mpe", "maxpe"):
            for s, v in stats(float(r[m]) for r in rs).items():
                row[f"{m}_{s}"] = v
        row["effort_mean"] = _mean(rs, "effort")
        row["failure_rate"] = _mean(rs, "failed")
        for c in CHANNELS:
            row[f"sat_{c}"] = _mean(rs, f"sat_{c}")
        t.rows.append(row)
    return t


def failure_causes_table(rows: Sequence[dict[str, Any]], conditions: Sequence[str],
                         notes: Sequence[str] = ()) -> Table:
    """Why trials ended early, per method group and condition: the share of its trials that
    ended at each limit (the trial's ``end``; the first limit broken counts) and the mean step
    of those ends as a share of the nominal episode.
    """
    cols = [Column("group", "Method", "s"), Column("condition", "Condition", "s"),
            Column("trials", "Trials", "d"), Column("failure_rate", "Failed", "%")]
    cols += [Column(f"end_{c}", c.replace("_", " "), "%") for c in END_CAUSES]
    cols += [Column("end_at", "Ended at (share of episode)", "%")]
    t = Table("failure_causes", "Why trials ended early (share of all trials)", cols,
              notes=list(notes))
    for (g, cond), rs in _method_groups(rows, conditions):
        ends = [r.get("end", "") for r in rs]
        failed = [r for r in rs if int(r["failed"])]
        row: dict[str, Any] = {"group": g, "condition": cond, "trials": len(rs),
                               "failure_rate": len(failed) / len(rs)}
        for c in END_CAUSES:
            row[f"end_{c}"] = sum(e == c for e in ends) / len(rs)
        row["end_at"] = (float(np.mean([int(r["steps"]) / max(int(r["nominal_steps"]), 1)
                                        for r in failed])) if failed else math.nan)
        t.rows.append(row)
    return t


def rl_vs_uic_table(rows: Sequence[dict[str, Any]], conditions: Sequence[str],
                    notes: Sequence[str] = ()) -> Table:
    """RL method groups vs the baselines, one row per group, columns per condition."""
    cols = [Column("group", "Controller", "s")]
    for cond in conditions:
        cols += [Column(f"{cond}_mpe", f"{cond} MPE (m)"),
                 Column(f"{cond}_maxpe", f"{cond} MaxPE (m)"),
                 Column(f"{cond}_effort", f"{cond} effort"),
                 Column(f"{cond}_failure_rate", f"{cond} failed", "%"),
                 Column(f"{cond}_sat_max", f"{cond} max sat", "%")]
    t = Table("rl_vs_uic", "RL controllers against the switched UIC baseline", cols,
              notes=list(notes))
    gorder = _group_order(rows)
    kinds = {r["group"]: r["kind"] for r in rows}
    ordered = sorted(gorder, key=lambda g: (kinds[g] != "rl", gorder[g]))
    groups = _group(rows, ("group", "condition"))
    for g in ordered:
        row: dict[str, Any] = {"group": g}
        for cond in conditions:
            rs = groups.get((g, cond), [])
            if not rs:
                continue
            row[f"{cond}_mpe"] = _mean(rs, "mpe")
            row[f"{cond}_maxpe"] = _mean(rs, "maxpe")
            row[f"{cond}_effort"] = _mean(rs, "effort")
            row[f"{cond}_failure_rate"] = _mean(rs, "failed")
            row[f"{cond}_sat_max"] = max(_mean(rs, f"sat_{c}") for c in CHANNELS)
        t.rows.append(row)
    if "UIC" not in kinds:
        t.notes.append("UIC baseline not evaluated in this run (add baselines=[uic]).")
    return t
