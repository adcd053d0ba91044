"""The report's rendering: report.md and report.html from the claims and runs (no computing).

Each claim is shown with ours, the paper's, the relative difference where both are numbers, its
tolerance and its verdict (`matches`, `differs`, `no paper number`); a `differs` row says why
where the reason is known, a `no paper number` row what was checked, and both link the run's
files that show it. The headline counts each verdict.
"""

from html import escape
from pathlib import Path

from drake_pfl.studies.outputs import RUN_FIGURES
from drake_pfl.studies.reproduce.claims import DIFFERS, MATCHES, NO_PAPER_NUMBER, headline, verdict_of
from drake_pfl.systems.pfl_controller import CONTROLLER_MODES

SECTIONS = {
    "paper": "The paper's results",
    "thrusters": "On the platform's real thrusters (beyond the paper: docs/thrusters.md)",
    "crane": "Crane transport: a moving suspension point, against input shaping (beyond the paper: docs/crane.md)",
}
CSS_CLASS = {MATCHES: "match", DIFFERS: "differ", NO_PAPER_NUMBER: "compare"}
# The figures of a scenario, in the order shown (pairs side by side: same width).
SCENARIO_FIGURES = ("comparison.png", "poles.png", "eigenvalues.png")
STYLE = """
html { overflow-x: hidden; }
body { font-family: sans-serif; margin: 1.5em auto; padding: 0 1em; max-width: 1320px; box-sizing: border-box; }
table { border-collapse: collapse; margin: 1em 0; width: 100%; table-layout: auto; }
td, th { border: 1px solid #bbb; padding: 4px 6px; vertical-align: top; overflow-wrap: anywhere; word-break: normal; }
th { background: #eee; } .match { background: #d7f5d7; } .differ { background: #f8d0d0; }
.compare { background: #eef; } .note { font-size: 90%; color: #333; }
td.why { font-size: 88%; }
.figures { display: grid; grid-template-columns: repeat(2, minmax(0, 1fr)); gap: 0.8em; align-items: start; }
table.claims { table-layout: fixed; }
table.claims col.scenario { width: 9%; } table.claims col.claim { width: 15%; } table.claims col.ours { width: 17%; }
table.claims col.paper { width: 13%; } table.claims col.rel { width: 6%; } table.claims col.tolerance { width: 11%; }
table.claims col.verdict { width: 7%; } table.claims col.why { width: 22%; }
figure { margin: 0; } img { max-width: 100%; height: auto; display: block; }
"""


def _relative(c) -> str:
    d = c.get("relative_difference")
    if d is None:
        return ""
    if isinstance(d, dict):
        return ", ".join(f"{k} " + ("–" if v is None else f"{100 * v:+.0f} %") for k, v in d.items())
    return f"{100 * d:+.0f} %"


def _note(c) -> str:
    """Why it differs, or what was checked (no paper number)."""
    v = verdict_of(c)
    if v == DIFFERS:
        return c.get("why") or "reason not known"
    if v == NO_PAPER_NUMBER:
        return "checked: " + c.get("checked", "")
    return ""


def _quick_text(quick, dropped) -> str:
    if not quick:
        return ""
    text = "Quick run (--quick): every run is shortened and Table II (which needs the full run) not computed"
    return (
        text
        + (f"; {len(dropped)} claim(s) that need the full run are left out: " + "; ".join(dropped) if dropped else "")
        + "."
    )


def report_markdown(claims, runs, seconds, *, quick=False, dropped=(), skipped=()) -> str:
    """The report as Markdown: each claim beside the paper's, with its tolerance and verdict;
    then the runs."""
    header = [
        "| scenario | claim | ours | paper | rel. diff | tolerance | verdict | why / checked | evidence |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    lines = ["# drake-pfl: the paper's results reproduced", "", headline(claims) + ".", ""]
    if quick:
        lines += [_quick_text(quick, dropped), ""]
    if skipped:
        lines += [f"Reused unchanged results of: {', '.join(skipped)} (rerun with --force).", ""]
    first = True
    for section, heading in SECTIONS.items():
        rows = [c for c in claims if c.get("section", "paper") == section]
        if not rows:
            continue
        if not first:
            lines += ["", f"## {heading}", ""]
        lines += header
        first = False
        for c in rows:
            v = verdict_of(c)
            cells = [
                c["scenario"],
                c["claim"],
                c["ours"],
                c["paper"] + f" ({c['where']})",
                _relative(c),
                c.get("tolerance", ""),
                f"**{v}**" if v == DIFFERS else v,
                _note(c),
                ", ".join(c.get("evidence", [])),
            ]
            lines.append("| " + " | ".join(x.replace("|", "\\|") for x in cells) + " |")
    lines += [
        "",
        "## Runs",
        "",
        "| scenario | controller | response time [s] | max abs u | outcome | wall [s] |",
        "|---|---|---|---|---|---|",
    ]
    fmt = _fmt_list
    lines += [
        f"| {r['scenario']} | {r['controller']} | {fmt(r['response_time_s'])} | {fmt(r['max_abs_u'])} | {r['outcome']} | {r['wall_time_s']:.2f} |"
        for r in runs
    ]
    lines += [
        "",
        f"Total time {seconds:.1f} s. Each run's figures and data are in SCENARIO/CONTROLLER/; "
        "Table II with a verdict per cell in table_ii.md.",
        "",
    ]
    return "\n".join(lines)


def _fmt_list(xs) -> str:
    return ", ".join("–" if x is None else f"{x:.3g}" for x in xs)


def _links(out: Path, files) -> str:
    return " ".join(f"<a href='{escape(f)}'>{escape(f)}</a>" if (out / f).exists() else escape(f) for f in files)


def report_html(
    out: Path, names, claims, runs, seconds, *, table_ii_html=None, quick=False, dropped=(), skipped=()
) -> str:
    """One standalone page: each claim beside the paper's, with its tolerance and verdict, Table
    II as a table with a verdict per cell (`table_ii_html`, from `table_ii.table_ii_html`), then each scenario's figures
    (linked relative to `out`). Fits a 1400 px window: tables wrap, images scale."""
    out = Path(out)
    columns = "".join(
        f"<col class='{c}'>" for c in ("scenario", "claim", "ours", "paper", "rel", "tolerance", "verdict", "why")
    )
    header = (
        f"<colgroup>{columns}</colgroup>"
        "<tr><th>scenario</th><th>claim</th><th>ours</th><th>paper</th><th>rel. diff</th><th>tolerance</th>"
        "<th>verdict</th><th>why / checked; evidence</th></tr>"
    )

    def table_rows(section):
        return "\n".join(
            f"<tr><td>{escape(c['scenario'])}</td><td>{escape(c['claim'])}</td><td>{escape(c['ours'])}</td>"
            f"<td>{escape(c['paper'])} <span class='note'>({escape(c['where'])})</span></td><td>{escape(_relative(c))}</td>"
            f"<td>{escape(c.get('tolerance', ''))}</td>"
            f"<td class='{CSS_CLASS[verdict_of(c)]}'>{verdict_of(c)}</td>"
            f"<td class='why'>{escape(_note(c))} {_links(out, c.get('evidence', []))}</td></tr>"
            for c in claims
            if c.get("section", "paper") == section
        )

    extra = "".join(
        f"<h2>{escape(heading)}</h2><table class='claims'>{header}\n{table_rows(section)}\n</table>"
        for section, heading in SECTIONS.items()
        if section != "paper" and any(c.get("section") == section for c in claims)
    )
    extra_figures = [
        f for f in ("margins.png", "motor_lag.png", "crane/crane.png", "crane/crane_swing.png") if (out / f).exists()
    ]
    if extra_figures:
        extra += (
            "<div class='figures'>"
            + "".join(f"<figure><img src='{f}' alt='{f}'><figcaption>{f}</figcaption></figure>" for f in extra_figures)
            + "</div>"
        )
    fmt = _fmt_list
    run_rows = "\n".join(
        f"<tr><td>{escape(r['scenario'])}</td><td>{escape(r['controller'])}</td><td>{fmt(r['response_time_s'])}</td>"
        f"<td>{fmt(r['max_abs_u'])}</td><td>{r['outcome']}</td><td>{r['wall_time_s']:.2f}</td></tr>"
        for r in runs
    )
    sections = []
    for name in names:
        # Two grids, so that each run figure of PFL-S stands beside the same of PFL-C.
        grids = (
            [f for f in SCENARIO_FIGURES if (out / name / f).exists()],
            [f"{mode}/{f}" for f in RUN_FIGURES for mode in CONTROLLER_MODES if (out / name / mode / f).exists()],
        )
        recordings = [
            f"{mode}/meshcat.html" for mode in CONTROLLER_MODES if (out / name / mode / "meshcat.html").exists()
        ]
        links = " ".join(f"<a href='{name}/{r}'>Meshcat replay ({r.split('/')[0]})</a>" for r in recordings)
        images = "".join(
            "<div class='figures'>"
            + "\n".join(
                f"<figure><img src='{name}/{f}' alt='{name} {f}'><figcaption>{f}</figcaption></figure>" for f in grid
            )
            + "</div>"
            for grid in grids
            if grid
        )
        sections.append(f"<section id='{name}'><h2>{escape(name)}</h2><p>{links}</p>{images}</section>")
    table_html = f"<h2 id='table-ii'>Table II</h2>{table_ii_html}" if table_ii_html else ""
    notes = "".join(
        f"<p class='note'>{escape(t)}</p>"
        for t in (
            _quick_text(quick, dropped),
            f"Reused unchanged results of: {', '.join(skipped)} (rerun with --force)." if skipped else "",
        )
        if t
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1">
<title>drake-pfl: the paper's results reproduced</title>
<style>{STYLE}</style></head><body>
<h1>drake-pfl: the paper's results reproduced</h1>
<p>{escape(headline(claims))}; total time {seconds:.1f} s. Scenarios: {", ".join(f"<a href='#{n}'>{escape(n)}</a>" for n in names)}.</p>
{notes}
<table class='claims'>{header}
{table_rows("paper")}
</table>
{table_html}
<h2>Runs</h2>
<table><tr><th>scenario</th><th>controller</th><th>response time [s]</th><th>max |u|</th><th>outcome</th><th>wall [s]</th></tr>
{run_rows}
</table>
{extra}
{"".join(sections)}
</body></html>
"""
