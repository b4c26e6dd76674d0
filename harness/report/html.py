"""``report.html``: one self-contained page (docs/design.md §6) — tables, the figures embedded as base64
PNG, the suite that produced it and the versions of everything involved. No external resource is
referenced, so the file can be mailed, archived or opened offline.

Issue 18 item 4 makes it a page to explore, with the script ``assets/report.js`` inlined: the
leaderboard tables sort by any column, and (given ``explore`` data,
:func:`harness.report.explore.collect_report_data`) a per-situation browser shows each test
situation's goals by cost, every method's choice and loss, the render of the situation where the
report made one, and an animated 3-D view of the chosen trajectory (the robot's collision spheres
placed by forward kinematics in the page, the robot on a drawn mount, drawn on a 2-D canvas).

A figure is added to the page by adding its PNG to ``images`` (``figures.py``); its caption comes
from :data:`CAPTIONS` or :func:`caption`."""

from __future__ import annotations

import base64
import html
import json
import platform
from importlib import metadata, resources
from typing import Any, Mapping, Sequence

from harness.evaluation import ExperimentResult

DISTRIBUTIONS = ("goalset-harness", "numpy", "scipy", "pandas", "scikit-learn", "torch", "matplotlib", "pin",
                 "pybullet", "python-fcl", "numba", "pydantic", "pluggy", "click")

CAPTIONS = {
    "fig9_left.png": "Fig. 9 (left): loss over the minimum cost per method; solid bars are the data-efficient "
                     "variants, transparent bars the vanilla ones, grey bars baselines; error bars are seeded "
                     "bootstrap 95 % intervals of the mean.",
    "fig9_right.png": "Fig. 9 (right): mean cost of the goal the method picks among n evenly spaced goals, "
                      "against the true minimum among them.",
    "fig8_similarity.png": "Fig. 8: loss over min against how different training is from test, learners vs "
                           "the random collision-free goal.",
    "fig4_polar.png": "Fig. 4: final cost of the optimizer started from each goal of one test situation, as a "
                      "function of the goal's yaw; best goal green star, worst red.",
    "fig6_truncation.png": "Fig. 6: actual vs predicted cost without and with truncation, and the validation "
                           "loss against the truncation threshold.",
    "fig4_scene.png": "Fig. 4 (left): the situation of the polar plot, every goal coloured by its final cost.",
}


def caption(name: str) -> str:
    if name in CAPTIONS:
        return CAPTIONS[name]
    if name.startswith("fig7_"):
        return (f"Fig. 7 ({name[5:-4]}): a test situation with the median loss of the best method, its chosen "
                "goal beside the best goal and the chosen run's trajectory.")
    if name.startswith("paired_"):
        return (f"Paired win rates ({name[7:-4]}): share of the shared test situations where the row's method "
                "loses less than the column's; * marks a Holm-significant paired Wilcoxon test.")
    if name.startswith("validation_"):
        return (f"Validation search ({name[11:-4]}): each method's criterion per grid combination, the chosen "
                "one starred.")
    return name

STYLE = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:2rem auto;max-width:1200px;
color:#222;padding:0 1rem}
h1{margin-bottom:.2rem}.meta{color:#555}
table{border-collapse:collapse;margin:.8rem 0;font-size:.9rem}
th,td{border:1px solid #ccc;padding:.25rem .5rem;text-align:right}th{background:#f2f2f2}
td.l,th.l{text-align:left}tr.baseline td{color:#555}
figure{margin:1.2rem 0}figure img{max-width:100%;border:1px solid #ddd}figcaption{color:#444;font-size:.9rem}
pre{background:#f7f7f7;border:1px solid #ddd;padding:.8rem;overflow:auto;font-size:.85rem}
.note{color:#8a5a00}
table.sortable th{cursor:pointer;user-select:none}table.sortable th[aria-sort=ascending]::after{content:" ▲"}
table.sortable th[aria-sort=descending]::after{content:" ▼"}
.explore{display:grid;grid-template-columns:minmax(0,1fr) minmax(0,1fr);gap:1rem;align-items:start}
.explore canvas{width:100%;border:1px solid #ccc;cursor:grab}.explore img{max-width:100%;border:1px solid #ddd}
.controls select{margin:0 .8rem .4rem .2rem;max-width:22rem}
"""


def versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for dist in DISTRIBUTIONS:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return out


def _e(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _num(value: Any, digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}" if isinstance(value, float) else _e(value)


def _v(value: Any) -> str:
    """The ``data-v`` sort key of a numeric cell (empty for none)."""
    return "" if not isinstance(value, (int, float)) or isinstance(value, bool) else repr(float(value))


def _rows_table(rows: Sequence[Mapping[str, Any]]) -> str:
    head = ("<thead><tr><th>group</th><th class='l'>method</th><th class='l'>variant</th>"
            "<th>loss over min % (mean)</th><th>median</th><th>95 % CI</th><th>best goal</th><th>collision free</th>"
            "<th>n</th><th>failed</th><th>excluded</th><th class='l'>hyper-parameters</th><th>fit s</th>"
            "<th>choose ms</th></tr></thead>")
    body = []
    for r in rows:
        loss = r["loss_over_min_pct"]
        ci = loss.get("ci95")
        hp = ", ".join(f"{k}={v}" for k, v in sorted(r["hyperparameters"].items())) or "–"
        cls = " class='baseline'" if r["variant"] is None else ""
        body.append(
            f"<tr{cls}><td>{_num(r.get('rank_group'))}</td><td class='l'>{_e(r['method'])}</td>"
            f"<td class='l'>{_e(r['variant'] or '–')}</td>"
            f"<td data-v='{_v(loss['mean'])}'>{_num(loss['mean'])}</td>"
            f"<td data-v='{_v(loss['median'])}'>{_num(loss['median'])}</td>"
            f"<td data-v='{_v(ci[0] if ci else None)}'>{'–' if not ci else f'[{ci[0]:.2f}, {ci[1]:.2f}]'}</td>"
            f"<td data-v='{_v(r['best_goal_rate'])}'>{_num(r['best_goal_rate'])}</td>"
            f"<td data-v='{_v(r['collision_free_rate'])}'>{_num(r['collision_free_rate'])}</td>"
            f"<td>{r['n_test_situations']}</td><td>{r.get('failed_choices', 0)}</td>"
            f"<td>{r.get('excluded_situations', 0)}</td><td class='l'>{_e(hp)}</td>"
            f"<td>{_num(r['fit_s'], 3)}</td><td>{_num(r['choose_ms'], 3)}</td></tr>"
        )
    return f"<table class='sortable'>{head}<tbody>{''.join(body)}</tbody></table>"


def _script() -> str:
    return resources.files("harness.report").joinpath("assets", "report.js").read_text("utf-8")


def _json_for_script(data: Any) -> str:
    """JSON safe inside ``<script>``: no ``</`` can end the element early."""
    return json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def _explorer(explore: Mapping[str, Any] | None) -> str:
    if not explore or not any(e["situations"] for e in explore.get("experiments", [])):
        return ""
    return f"""<h2 id='situations'>Test situations</h2>
<p>Each test situation: its goals by final cost, every method's choice and loss, and the chosen trajectory
animated in 3-D (the robot's collision spheres, on its mount beside the table; the blue line is the path of the
hand). Tables sort by a click on a column.</p>
<div class='controls'>experiment <select id='explore-experiment'></select> situation
<select id='explore-situation'></select> trajectory of <select id='explore-method'></select></div>
<div class='explore'><div><canvas id='explore-canvas' width='640' height='480'></canvas>
<p id='explore-caption' class='meta'></p><div id='explore-render'></div></div>
<div><h3>Goals by final cost</h3><table id='explore-goals' class='sortable'><thead><tr><th>rank</th><th>goal (yaw index)
</th><th>yaw °</th><th>final cost</th><th class='l'>status</th></tr></thead><tbody></tbody></table>
<h3>Choices</h3><table id='explore-choices' class='sortable'><thead><tr><th class='l'>method</th>
<th class='l'>choice</th><th>loss over min %</th><th>final cost</th><th class='l'>status</th><th>trajectory</th></tr>
</thead><tbody></tbody></table></div></div>
<script type='application/json' id='explore-data'>{_json_for_script(explore)}</script>"""


def _curves(result: ExperimentResult) -> str:
    parts = []
    for m in result.methods:
        if not m.validation_curve:
            continue
        cells = "".join(
            f"<tr><td class='l'>{_e(json.dumps(e['params'], sort_keys=True, default=str))}</td>"
            f"<td>{_num(e['loss_over_min_pct'])}</td><td>{e.get('n_situations', '–')}</td></tr>"
            for e in m.validation_curve
        )
        parts.append(f"<details><summary>validation search: {_e(m.label)} — chose "
                     f"{_e(json.dumps(m.hyperparameters, sort_keys=True, default=str))}</summary>"
                     f"<table><tr><th class='l'>parameters</th><th>validation loss over min %</th><th>n</th></tr>"
                     f"{cells}</table></details>")
    return "".join(parts)


def _image(name: str, png: bytes, caption: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return (f"<figure id='{_e(name)}'><img alt='{_e(name)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{_e(caption)} <code>figures/{_e(name)}</code></figcaption></figure>")


def render_html(board: Mapping[str, Any], experiments: Sequence[ExperimentResult], suite_yaml: str,
                description: str, images: Mapping[str, bytes], notes: Sequence[str] = (),
                explore: Mapping[str, Any] | None = None) -> str:
    """The report page as a string."""
    ds = board["dataset"]
    splits = ", ".join(f"{_e(k)}: {v}" for k, v in ds["situations"].items())
    by_name = {e.name: e for e in experiments}
    sections = []
    for exp in board["experiments"]:
        title = _e(exp["name"]) + (f" <small>(similarity {_e(exp['similarity'])})</small>"
                                   if exp.get("similarity") is not None else "")
        result = by_name.get(exp["name"])
        exp_notes = list(result.notes) if result is not None else []
        excluded = max((r.get("excluded_situations", 0) for r in exp["rows"]), default=0)
        if excluded:
            exp_notes.append(f"{excluded} test situation(s) had no successful goal run and are excluded "
                             "from every row (kept in choices.csv with excluded=true).")
        failed = sum(r.get("failed_choices", 0) for r in exp["rows"])
        if failed:
            exp_notes.append(f"{failed} chosen run(s) failed; each is scored as its situation's worst goal.")
        sections.append(
            f"<h2 id='exp-{_e(exp['name'])}'>Experiment {title}</h2>{_rows_table(exp['rows'])}"
            + "".join(f"<p class='note'>{_e(n)}</p>" for n in exp_notes)
            + (_curves(result) if result is not None else "")
        )
    figures = [_image(n, png, caption(n)) for n, png in images.items()]
    vers = "".join(f"<tr><td class='l'>{_e(k)}</td><td class='l'>{_e(v)}</td></tr>" for k, v in versions().items())
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{_e(board['suite'])} — goalset-harness report</title>
<style>{STYLE}</style></head><body>
<h1>{_e(board['suite'])}</h1>
<p class="meta">{_e(description)}</p>
<p class="meta">goalset-harness {_e(board['harness_version'])} · git {_e(board['git'])} · created {_e(board['created'])}</p>
<p>Situations — {splits}. Optimizer runs: {ds['optimizer_runs']} ({ds['cached_runs']} from the cache),
{ds['wall_s']:.1f} s wall time.</p>
<p>Loss over min = 100 (U<sub>chosen</sub> − U<sub>min</sub>) / U<sub>min</sub> per test situation, U<sub>min</sub>
the best final cost over every goal of the situation; lower is better. Rows are sorted by the mean.</p>
{''.join(f"<p class='note'>{_e(n)}</p>" for n in notes)}
{''.join(sections)}
{_explorer(explore)}
<h2>Figures</h2>
{''.join(figures) if figures else '<p>No figure: this suite produces none of their data.</p>'}
<h2>Suite</h2>
<pre>{_e(suite_yaml)}</pre>
<h2>Versions</h2>
<table>{vers}</table>
<script>{_script()}</script>
</body></html>
"""
