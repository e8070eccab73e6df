"""One report per co-simulation: ``report.html`` and its Markdown twin ``report.md``.

The report is rendered from the summary :func:`neurovla_host.cosim.cosimulate` returns (as
``summary.json`` holds it) and the figures :func:`neurovla_host.cosim.plot_cosim` wrote into
the same directory; nothing is recomputed here. :func:`build_document` turns the summary
into a list of neutral blocks (headings, paragraphs, tables, images, code), and two
renderers write them: :func:`render_html` (self-contained: the figures inlined as base64
``data:`` URIs, the style inline, no script, nothing fetched) and :func:`render_markdown`
(the figures referenced by their relative file names).

Sections: the run, the verdict (bit-exact steps of steps), the design (config, network,
array, dataflow, weight placement), latency against the control period, resources and
energy per family, the actions (float policy, RTL and the recorded action), cycles over
time, the spike raster, the reflex contacts when there are any, the commands that reproduce
each number, and every summary field.
"""

from __future__ import annotations

import base64
import html
import json
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spinal_hw.fsutil import atomic_file

__all__ = ["REPORT_HTML", "REPORT_MD", "Block", "build_document", "flatten", "fmt",
           "render_html", "render_markdown", "resource_lines", "write_report"]

REPORT_HTML = "report.html"
REPORT_MD = "report.md"

#: The figures of :func:`neurovla_host.cosim.plot_cosim`, in report order, with captions.
FIGURES = {
    "actions.png": "First action of each chunk over the first episode: the float policy, the "
                   "RTL, and the recorded action the policy imitates.",
    "cycles.png": "Accelerator cycles per control step (both refinement passes).",
    "raster.png": "Spike raster of one control step (its last refinement pass).",
}
_FAMILY_NAMES = {"xilinx7": "Xilinx 7-series", "ecp5": "Lattice ECP5",
                 "ice40": "Lattice iCE40 UltraPlus"}


def fmt(value: Any) -> str:
    """A summary value as the report prints it (floats to 4 significant digits)."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        return json.dumps(value) if any(isinstance(v, (dict, list)) for v in value) \
            else "[" + ", ".join(fmt(v) for v in value) + "]"
    return str(value)


def _count(value: Any) -> str:
    """A resource count: whole numbers with thousands separators (the model's are unrounded
    estimates, so to one decimal below 100)."""
    if value is None:
        return "none"
    v = float(value)
    return f"{v:,.0f}" if v.is_integer() or v >= 100 else f"{v:,.1f}"


def flatten(data: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    """``(dotted key, scalar)`` pairs of a nested summary (list items as ``key[i]``)."""
    if isinstance(data, dict):
        for key, value in data.items():
            yield from flatten(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(data, list) and any(isinstance(v, (dict, list)) for v in data):
        for i, value in enumerate(data):
            yield from flatten(value, f"{prefix}[{i}]")
    else:
        yield prefix, data


# -- the document: neutral blocks ---------------------------------------------------------
@dataclass
class Block:
    """One piece of the report. ``kind`` is ``h1``, ``h2``, ``p`` (text, with ```code```
    spans and ``**bold**``), ``list`` (``items``), ``table`` (``header``, ``rows``), ``img``
    (``text`` the file name, ``caption``), ``code`` (``text``) or ``details`` (a table
    shown collapsed in HTML)."""

    kind: str
    text: str = ""
    items: list[str] = field(default_factory=list)
    header: list[str] = field(default_factory=list)
    rows: list[list[str]] = field(default_factory=list)
    caption: str = ""


def _p(text: str) -> Block:
    return Block("p", text)


def _run_blocks(s: dict[str, Any]) -> list[Block]:
    out = [Block("h1", "spinal-hw co-simulation report"),
           _p(f"Backend `{s.get('backend')}`, dataset `{s.get('dataset')}`, episodes "
              f"{fmt(s.get('episodes'))}, policy `{s.get('policy') or 'given'}`: "
              f"{s.get('steps', 0)} control steps at {fmt(s.get('control_hz'))} Hz "
              f"(`control_hz`), {fmt(s.get('cortex_calls'))} cortex calls "
              f"(`cortex_calls`).")]
    if s.get("missing_channels"):
        out.append(_p(f"Channels the dataset lacks, zero-filled (`missing_channels`): "
                      f"{', '.join(s['missing_channels'])}."))
    return out


def _verdict(s: dict[str, Any]) -> list[Block]:
    steps, exact = s.get("steps", 0), s.get("bit_exact_steps", 0)
    word = "bit-exact" if steps and exact == steps else "NOT bit-exact"
    out = [Block("h2", "Verdict"),
           _p(f"**{exact} of {steps}** control steps bit-exact against the golden model "
              f"(`bit_exact_steps` / `steps`): {word} (`bit_exact` {fmt(s.get('bit_exact'))})."
              " Every inference's actions and per-layer per-step spike counts are compared.")]
    if "error" in s:
        out.append(_p(f"The run ended early at control step {s.get('died_at_step')} "
                      f"(`died_at_step`): {s['error']}"))
    if s.get("input_clipped") is not None:
        out.append(_p(f"Latent elements the input quantiser clipped (`input_clipped`): "
                      f"{fmt(s['input_clipped'])}."))
    sat = s.get("saturations")
    if sat:
        out.append(_p(f"Saturations in the accelerator over the run (`saturations`): "
                      f"{fmt(sat['total'])} in all; synaptic current per layer "
                      f"{', '.join(map(fmt, sat['current']))}, membrane per layer "
                      f"{', '.join(map(fmt, sat['membrane']))}, output words "
                      f"{fmt(sat['output'])}."))
    return out


def _design(s: dict[str, Any]) -> list[Block]:
    d = s.get("design")
    if not d:
        return []
    n = d["network"]
    rows = [["config", f"`{d.get('config', 'not recorded')}`"],
            ["network (`design.network`)",
             f"{n['d_in']} -> {n['hidden']} LIF -> {n['blocks']} x {n['hidden']} LIF -> "
             f"{n['integrator']} integrator -> {n['d_out']}, T = {n['timesteps']} "
             f"(residual {fmt(n['residual'])}, LayerNorm {fmt(n['layer_norm'])})"],
            ["layers (`design.layers`)", ", ".join(f"{a} x {b}" for a, b in d["layers"])],
            ["array (`design.rows` x `design.columns`)",
             f"{d['rows']} rows x {d['columns']} columns = {d['pes']} PEs (`design.pes`)"],
            ["dataflow (`design.dataflow`)", d["dataflow"]],
            ["clock (`design.clock_mhz`)", f"{fmt(d['clock_mhz'])} MHz"],
            ["weight placement (`design.weights`)",
             f"{d['weights']}: {d['weight_bits_total']:,} weight bits "
             f"(`design.weight_bits_total`); on-chip budget (`design.weight_budget_kbit`) "
             + ("unlimited" if d["weight_budget_kbit"] is None
                else f"{fmt(d['weight_budget_kbit'])} kbit")]]
    if d["weights"] == "external":
        rows.append(["external port", f"{d['external_bus_bits']}-bit beats, "
                     f"{d['beats_per_row']} per row, {d['external_latency']} cycles latency"])
    if "artifact" in d:
        rows.append(["artifact (`design.artifact`)", f"`{d['artifact']}`"])
    return [Block("h2", "Design"), Block("table", header=["", "value"], rows=rows)]


def _latency(s: dict[str, Any]) -> list[Block]:
    if "cycles_max" not in s:
        return [Block("h2", "Latency against the control period"),
                _p("No cycle counts: no step ran, or the backend counts no cycles (float, "
                   "emulation).")]
    rows = [["cycles per control step, mean (`cycles_mean`)", fmt(s["cycles_mean"])],
            ["cycles per control step, worst (`cycles_max`)", fmt(s["cycles_max"])],
            [f"latency at {fmt(s['clock_mhz'])} MHz, worst (`latency_ms_at_clock`)",
             f"{fmt(s['latency_ms_at_clock'])} ms"],
            ["latency, mean (`latency_ms_mean`)", f"{fmt(s['latency_ms_mean'])} ms"],
            ["control period (`control_period_ms`)", f"{fmt(s['control_period_ms'])} ms"],
            ["worst latency / period (`latency_share_of_period`)",
             f"{100 * s['latency_share_of_period']:.3g} %"],
            ["fits the control period (`fits_control_period`)",
             fmt(s["fits_control_period"])]]
    split = s.get("time_split_s")
    text = ("Cycles and latency are per control step: the two refinement passes run one "
            "after the other on the accelerator.")
    if split:
        text += (" Host wall time (`time_split_s`, seconds): "
                 + ", ".join(f"{k} {fmt(v)}" for k, v in split.items()) + ".")
    return [Block("h2", "Latency against the control period"),
            Block("table", header=["figure", "value"], rows=rows), _p(text)]


def _resources(s: dict[str, Any]) -> list[Block]:
    res = s.get("resources")
    if not res:
        return []
    energy = s.get("energy_per_family", {})
    source = s.get("resources_source", "model")
    header = ["family", "LUT", "FF", "BRAM", "BRAM unit", "DSP"]
    if source == "synthesis":
        header += ["model LUT / FF"]
    header += ["energy / inference", "power", "energy / control step"]
    rows = []
    for name, r in res.items():
        row = [f"{_FAMILY_NAMES.get(name, name)} (`{name}`)", _count(r["lut"]),
               _count(r["ff"]), _count(r["bram"]), r["bram_unit"], _count(r["dsp"])]
        if source == "synthesis":
            row.append(f"{_count(r['model']['lut'])} / {_count(r['model']['ff'])}")
        e = energy.get(name)
        row += ([f"{fmt(e['energy_uj'])} uJ", f"{fmt(e['power_mw'])} mW",
                 f"{fmt(e['energy_uj_per_control_step'])} uJ"] if e else ["none"] * 3)
        rows.append(row)
    first = next(iter(res.values()))
    model = first["model"]
    if source == "synthesis":
        tools = sorted({r["synthesis"]["tool"] for r in res.values()})
        cached = all(r["synthesis"]["cached"] for r in res.values())
        where = (f"Resources from synthesis (`resources_source` synthesis): {'; '.join(tools)}"
                 f"{', served from the cache' if cached else ''}; the analytic model's "
                 "LUT / FF beside them.")
    else:
        where = ("Resources from the analytic model (`resources_source` model, "
                 "`spinal_hw/resources.py`), fitted on "
                 f"{model['points']} syntheses by {model['tool']}; "
                 + ("calibrated on this generator" if model["calibrated_on_this_generator"]
                    else "NOT calibrated on this generator (its sources changed since the "
                         "fit: `bench/estimate.py --calibrate`)")
                 + " (`resources.<family>.model.calibrated_on_this_generator`). Its BRAM "
                 "counts each memory's blocks at its geometry, by the rule Yosys' memory "
                 "mapper follows (`docs/estimates.md`); `--synthesize` runs the synthesis "
                 "itself.")
    text = [where, "Energy per inference from the accelerator's own event counters over "
            "the run, with each family's coefficients (`energy_per_family.<family>`, "
            "`configs/energy/<family>.yaml`): first-order estimates, dominated by the "
            "assumed device static power, not board measurements."]
    out = [Block("h2", "Resources and energy per family"),
           Block("table", header=header, rows=rows), *(_p(t) for t in text)]
    caveats = sorted({c for r in res.values() for c in r["model"]["caveats"]})
    if caveats:
        out.append(Block("list", items=[f"Model caveat (`resources.<family>.model.caveats`): "
                                        f"{c}" for c in caveats]))
    return out


def _actions(s: dict[str, Any], figures: list[str]) -> list[Block]:
    out = [Block("h2", "Actions")]
    if "action_rmse_quant_vs_float" in s:
        out.append(Block("table", header=["figure", "value"], rows=[
            ["RTL vs float policy, RMS (`action_rmse_quant_vs_float`)",
             fmt(s["action_rmse_quant_vs_float"])],
            ["RTL vs float policy, largest (`action_max_abs_quant_vs_float`)",
             fmt(s["action_max_abs_quant_vs_float"])],
            ["float policy vs recording, RMS (`action_rmse_float_vs_recorded`)",
             fmt(s["action_rmse_float_vs_recorded"])]]))
        out.append(_p("In normalised action units (the dataset's q99 channels span "
                      "[-1, 1]); the first action of each chunk."))
    if "actions.png" in figures:
        out.append(Block("img", "actions.png", caption=FIGURES["actions.png"]))
    return out


def _figure(title: str, name: str, figures: list[str]) -> list[Block]:
    if name not in figures:
        return []
    return [Block("h2", title), Block("img", name, caption=FIGURES[name])]


def _reflex(s: dict[str, Any]) -> list[Block]:
    contacts = s.get("reflex_contacts") or []
    if not contacts:
        return []
    rows = [[str(c["episode"]), str(c["onset_step"]), fmt(c["peak_force_n"]),
             "missed" if c["latency_ms"] is None else f"{fmt(c['latency_ms'])} ms"]
            for c in contacts]
    return [Block("h2", "Reflex contacts"),
            Block("table", header=["episode", "onset step", "peak force (N)", "latency"],
                  rows=rows),
            _p(f"Worst latency (`reflex_latency_ms`): {fmt(s.get('reflex_latency_ms'))} ms; "
               f"contacts never withdrawn from (`reflex_missed`): "
               f"{fmt(s.get('reflex_missed'))}. From the recorded wrench spike to the first "
               "RTL command away from the obstacle, plus the accelerator's latency of that "
               "step; an open-loop replay (`reflex_contacts`).")]


def _commands(s: dict[str, Any]) -> list[Block]:
    cmds = s.get("commands")
    if not cmds:
        return []
    out = [Block("h2", "Reproduce"),
           _p("This run (every figure above: the verdict, cycles, latency, actions, "
              "energy per family, the contacts and, from the analytic model, the resources), "
              "from the repository root:"),
           Block("code", cmds["cosim"])]
    if "estimate" in cmds:
        out += [_p("The resources by synthesis (Yosys, cached under `build/estimate`; the "
                   "same figures as `cosim --synthesize`, beside the analytic model's):"),
                Block("code", cmds["estimate"])]
    if "verify" in cmds:
        out += [_p("The artifact's RTL against the golden model and the cycle model on "
                   "random latent vectors (bit-exactness, cycles, energy):"),
                Block("code", cmds["verify"])]
    return out


def _fields(s: dict[str, Any]) -> list[Block]:
    rows = [[f"`{k}`", fmt(v)] for k, v in flatten(s)]
    return [Block("h2", "Every summary field"),
            Block("details", "summary.json, flattened", header=["field", "value"], rows=rows)]


def build_document(summary: dict[str, Any], figures: list[str]) -> list[Block]:
    """The report's blocks from ``summary`` (``figures``: the file names that exist)."""
    return [*_run_blocks(summary), *_verdict(summary), *_design(summary),
            *_latency(summary), *_resources(summary), *_actions(summary, figures),
            *_figure("Cycles over time", "cycles.png", figures),
            *_figure("Spike raster", "raster.png", figures), *_reflex(summary),
            *_commands(summary), *_fields(summary)]


# -- rendering -----------------------------------------------------------------------------
_INLINE = re.compile(r"`([^`]+)`|\*\*([^*]+)\*\*")


def _html_inline(text: str) -> str:
    parts, pos = [], 0
    for m in _INLINE.finditer(text):
        parts.append(html.escape(text[pos:m.start()]))
        parts.append(f"<code>{html.escape(m[1])}</code>" if m[1] is not None
                     else f"<strong>{html.escape(m[2])}</strong>")
        pos = m.end()
    parts.append(html.escape(text[pos:]))
    return "".join(parts)


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{_html_inline(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_html_inline(c)}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


_STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left;
         vertical-align: top; }
th { background: #f2f2f2; }
code, pre { font-family: monospace; background: #f5f5f5; }
pre { padding: 0.6em; white-space: pre-wrap; word-break: break-all; }
figure { margin: 0.6em 0; } img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; }
"""


def render_html(blocks: list[Block], images: dict[str, bytes]) -> str:
    """Self-contained HTML of ``blocks``; ``images`` maps each figure's file name to its PNG
    bytes, inlined as ``data:image/png;base64`` URIs."""
    body = []
    for b in blocks:
        if b.kind in ("h1", "h2"):
            body.append(f"<{b.kind}>{_html_inline(b.text)}</{b.kind}>")
        elif b.kind == "p":
            body.append(f"<p>{_html_inline(b.text)}</p>")
        elif b.kind == "list":
            body.append("<ul>" + "".join(f"<li>{_html_inline(i)}</li>" for i in b.items)
                        + "</ul>")
        elif b.kind == "table":
            body.append(_html_table(b.header, b.rows))
        elif b.kind == "details":
            body.append(f"<details><summary>{html.escape(b.text)}</summary>"
                        f"{_html_table(b.header, b.rows)}</details>")
        elif b.kind == "code":
            body.append(f"<pre><code>{html.escape(b.text)}</code></pre>")
        elif b.kind == "img":
            data = base64.b64encode(images[b.text]).decode("ascii")
            body.append(f'<figure><img alt="{html.escape(b.text)}" '
                        f'src="data:image/png;base64,{data}"><figcaption>'
                        f"{_html_inline(b.caption)} ({html.escape(b.text)})</figcaption>"
                        "</figure>")
        else:
            raise ValueError(f"unknown report block kind {b.kind!r}")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<title>spinal-hw co-simulation report</title>"
            f"<style>{_STYLE}</style></head>\n<body>\n" + "\n".join(body)
            + "\n</body></html>\n")


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_markdown(blocks: list[Block]) -> str:
    """Markdown of ``blocks``; figures referenced by their relative file names."""
    out = []
    for b in blocks:
        if b.kind == "h1":
            out.append(f"# {b.text}")
        elif b.kind == "h2":
            out.append(f"## {b.text}")
        elif b.kind == "p":
            out.append(b.text)
        elif b.kind == "list":
            out.append("\n".join(f"- {i}" for i in b.items))
        elif b.kind in ("table", "details"):
            lines = ["| " + " | ".join(_md_cell(h) for h in b.header) + " |",
                     "| " + " | ".join("---" for _ in b.header) + " |"]
            lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in b.rows]
            out.append((f"{b.text}:\n\n" if b.kind == "details" else "") + "\n".join(lines))
        elif b.kind == "code":
            out.append(f"```sh\n{b.text}\n```")
        elif b.kind == "img":
            out.append(f"![{b.text}]({b.text})\n\n{b.caption}")
        else:
            raise ValueError(f"unknown report block kind {b.kind!r}")
    return "\n\n".join(out) + "\n"


def write_report(out: Path, summary: dict[str, Any]) -> tuple[Path, Path]:
    """Write ``out/report.html`` and ``out/report.md`` (atomically) from ``summary`` and the
    figures in ``out``; returns their paths."""
    out = Path(out)
    figures = [name for name in FIGURES if (out / name).is_file()]
    blocks = build_document(summary, figures)
    images = {name: (out / name).read_bytes() for name in figures}
    page = render_html(blocks, images)
    text = render_markdown(blocks)
    atomic_file(out / REPORT_HTML, lambda tmp: tmp.write_text(page, encoding="utf-8"))
    atomic_file(out / REPORT_MD, lambda tmp: tmp.write_text(text, encoding="utf-8"))
    return out / REPORT_HTML, out / REPORT_MD


# -- text lines for the command line --------------------------------------------------------
def resource_lines(summary: dict[str, Any]) -> list[tuple[str, str]]:
    """``(label, text)`` lines of a summary's resources and energy per family, for the
    ``cosim`` and ``verify`` text output."""
    lines = []
    source = summary.get("resources_source")
    energy = summary.get("energy_per_family", {})
    for name, r in summary.get("resources", {}).items():
        text = (f"{_count(r['lut'])} LUT, {_count(r['ff'])} FF, {_count(r['bram'])} BRAM, "
                f"{_count(r['dsp'])} DSP ({source}")
        if source == "model":
            text += ("" if r["model"]["calibrated_on_this_generator"]
                     else ", NOT calibrated on this generator")
            text += f", {len(r['model']['caveats'])} caveat(s)" if r["model"]["caveats"] else ""
        else:
            text += f"; model {_count(r['model']['lut'])} LUT, {_count(r['model']['ff'])} FF"
        text += ")"
        if name in energy:
            e = energy[name]
            text += f"; {e['energy_uj']:.4g} uJ per inference ({e['power_mw']:.3g} mW)"
        lines.append((f"resources.{name}", text))
    caveats = sorted({c for r in summary.get("resources", {}).values()
                      for c in r["model"]["caveats"]})
    lines += [("model caveat", c) for c in caveats]
    return lines

