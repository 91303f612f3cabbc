"""Figures and the HTML section of a discrepancy diagnosis (also part of the main report)."""
from __future__ import annotations

import math

import numpy as np

from jackdem.calib.plots import subplots

from .detection import describe_limit
from .parts import gap_by_part, others_text, parameter_text, part_sentence, segment_shares
from .measured import Measured, noise_sd


_QUANTITIES = {"total_kN": "total resistance", "q_kPa": "deviator stress q",
               "volumetric_strain": "volumetric strain", "strain": "vertical strain",
               "outer_kN": "outer friction", "inner_kN": "inner friction", "tip_kN": "tip force"}


def _channel_title(channel) -> str:
    """A measured channel in words: 'biaxial, σ3 = 100 kPa: deviator stress q'."""
    quantity = _QUANTITIES.get(channel.quantity, channel.quantity)
    test = getattr(channel, "test", None)
    level = getattr(channel, "sigma3_kPa", None)
    if test == "biaxial" and level is not None:
        return f"biaxial, σ3 = {level:g} kPa: {quantity}"
    if test == "oedometer":
        return f"oedometer: {quantity}"
    return quantity


def curves_figure(measured: Measured, diagnosis):
    """Measured (mean ± 2 SE) beside the model before and after each added effect
    (``diagnosis``: a :class:`~jackdem.pipeline.discrepancy.workflow.Diagnosis`)."""
    sims, result = diagnosis.curves, diagnosis.document
    sd, _ = noise_sd(measured)
    n = len(measured.channels)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    size = (6.4, 4.6) if measured.model == "pile" else (4.2, 3.2)  # pile: one wide panel
    fig, axes = subplots(rows, cols, figsize=(size[0] * cols, size[1] * rows),
                             squeeze=False)
    styles = ["k--"] + ["r-", "b-", "g-"] if result.get("found") else ["k--", "r:", "g:"]
    for ax, c in zip(axes.flat, measured.channels):
        x = c.x
        if measured.model == "pile":
            ax.errorbar(c.mean, x, xerr=2 * sd[c.name], fmt="o", ms=3, color="tab:blue",
                        label="measured (±2 SE)")
            for k in range(c.replicates):
                ax.plot(c.y[k], x, color="tab:blue", lw=0.5, alpha=0.4)
            for (name, sim), style in zip(sims.items(), styles):
                ax.plot(sim[c.name], x, style, label=f"model {name}")
            ax.set_ylim(float(np.nanmax(x)) + 0.1, 0)
            ax.set(xlabel="resistance (kN)", ylabel="tip depth (m)")
        else:
            scale = 100.0 if c.x_name == "axial_strain" else 1.0
            ax.errorbar(x * scale, c.mean, yerr=2 * sd[c.name], fmt="o", ms=3,
                        color="tab:blue", label="measured (±2 SE)")
            for (name, sim), style in zip(sims.items(), styles):
                ax.plot(x * scale, sim[c.name], style, label=f"model {name}")
            ax.set(xlabel="axial strain (%)" if scale == 100 else c.x_name, ylabel=c.quantity)
        ax.set_title(_channel_title(c), fontsize=9)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    # pile curves rise to the right, so their lower left is empty
    axes.flat[0].legend(fontsize=7, loc="lower left" if measured.model == "pile" else "best")
    fig.tight_layout()
    return fig


def gap_figure(result: dict):
    """RMS standardised residual per segment, before and after (1 = the noise level)."""
    import textwrap

    segs = result["segments"]
    labels = [textwrap.fill(s["label"] + (" *" if s["significant"] else ""), 45)
              for s in segs]
    lines = sum(label.count("\n") + 1 for label in labels)
    fig, ax = subplots(figsize=(9.0, 0.3 * lines + 0.25 * len(segs) + 1.6))
    y = np.arange(len(segs))
    before = [s["rms_z"] for s in segs]
    after = [s.get("rms_z_after") or 0.0 for s in segs]
    ax.barh(y - 0.2, before, 0.4, color="tab:grey", label="before")
    ax.barh(y + 0.2, after, 0.4, color="tab:red",
            label="after" if result.get("found") else "after (nothing added)")
    ax.axvline(1.0, color="k", ls=":", lw=1)
    ax.set_yticks(y, labels, fontsize=7)
    ax.invert_yaxis()
    ax.set(xlabel="RMS standardised residual (1 = noise; * significant before)",
           title=f"gap {result['gap_before']['rms_z']:.2f} -> {result['gap_after']['rms_z']:.2f}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


SECTION = """
<section class="discrepancy" id="discrepancy-{{ slug }}">
<h3>Discrepancy diagnosis: {{ title }}</h3>
{% if note %}<p><i>{{ note | safe }}</i></p>{% endif %}
<p><b>{{ r.verdict }}.</b>
{% for e in r.named_effects %} Named: <b>{{ e.name }}</b>
({{ e.parameters | parameter_text }};
ΔBIC {{ '%.0f' % e.delta_bic }}{% if e.specimen_range %}; a change of specimen and the noise move it
within {% for k, v in e.specimen_range.items() %}{{ k }} {{ '%.3g' % v[0] }}–{{ '%.3g' % v[1] }}{% if not loop.last %}, {% endif %}{% endfor %}, 1 SD{% set wider = (e.sd_of_effect or {}).range_if_model_averages %}{% if wider and wider['8'] %},
measured on {{ e.sd_of_effect.specimen_from }}; a model averaging 8 specimens would narrow it to {% for k, v in wider['8'].items() %}{{ '%.3g' % v[0] }}–{{ '%.3g' % v[1] }}{% if not loop.last %}, {% endif %}{% endfor %}{% endif %}{% endif %}){% if e.at_bound %}, with {{ e.at_bound | join(' and ') }}: the fit would have gone further{% endif %}.{% if e.widened %}
The first fit ended on its range ({{ e.widened.first_fit.parameters | parameter_text }}, χ² {{ '%.1f' % e.widened.first_fit.chi2 }});
the range was widened once to its physical limit ({% for k, v in e.widened.range.items() %}{{ k }} {{ '%g' % v[0] }}..{{ '%g' % v[1] }}: {{ e.widened.why[k] }}{% if not loop.last %}; {% endif %}{% endfor %})
and refitted: {{ e.widened.widened_fit.parameters | parameter_text }}, χ² {{ '%.1f' % e.widened.widened_fit.chi2 }}.{% endif %}{% for key, m in (e.implied_macro or {}).items() %}
In lab terms, {{ key | replace('_', ' ') }} at {{ '%.2g' % m.factor }}× its strength: c = {{ '%.1f' % m.c_kPa }} kPa,
φ = {{ '%.1f' % m.phi_deg }}° (c = 0 fit {{ '%.1f' % m.phi_c0_deg }}°), Es = {{ '%.1f' % m.es_MPa }} MPa, against Table 1's
c = {{ m.table1.c_kPa if m.table1.c_kPa is not none else '/' }} kPa, φ = {{ m.table1.phi_deg }}°, Es = {{ m.table1.es_MPa }} MPa ({{ m.particles }}-disc specimens, seeds {{ m.seeds | join(', ') }}).{% endfor %}{% endfor %}
Gap (RMS standardised residual, 1 = noise): {{ '%.2f' % r.gap_before.rms_z }} before,
{{ '%.2f' % r.gap_after.rms_z }} after ({{ '%.0f' % (100 * r.gap_shrink) }} % smaller){% if r.gap_floor and r.gap_floor.rms_z %}, {{ '%.2f' % r.gap_floor.rms_z }} at the noise floor{% if r.gap_closed_above_floor is not none %}: the added effects closed {{ '%.0f' % (100 * r.gap_closed_above_floor) }} % of the χ² above it{% endif %}{% endif %};
{{ r.runs }} model runs, {{ '%.0f' % r.seconds }} s{% if r.runs_reused %} (and {{ r.runs_reused }} reused from earlier diagnoses){% endif %}.
{% if not r.found and r.ranking and r.ranking[0].delta_bic > 0 %}{% for row in r.ranking[:2] %}
{{ 'Nearest' if loop.first else 'Next' }}: {{ row.name }} closes {{ '%.0f' % (100 * row.closes_excess) }} % of the χ² beyond the noise{% if row.at_bound %}, with {{ row.at_bound | join(' and ') }}{% endif %}.{% endfor %}
An effect is named only when it closes at least half.{% endif %}</p>
<p class="small">Each candidate is fitted by the model runs its row counts: "best parameters"
is the best of those runs; the "linear estimate" is where a straight-line fit of the
curves' sensitivity would put it. They differ where the response is not linear; the run
decides, and an estimate "not checked" was not worth a run.</p>
<table><tr><th>candidate</th><th>k</th><th>best parameters</th><th>χ² before</th>
<th>χ² best</th><th>closes</th><th>ΔBIC</th><th>runs</th><th>bounds; linear estimate</th></tr>
{% for row in r.ranking %}<tr><td>{{ row.name }}</td><td>{{ row.k }}</td>
<td>{{ row.parameters | parameter_text }}</td>
<td>{{ '%.1f' % row.chi2_before }}</td><td>{{ '%.1f' % row.chi2_best }}</td>
<td>{{ '%.0f' % (100 * row.closes) }} %</td><td>{{ '%.1f' % row.delta_bic }}</td>
<td>{{ row.runs }}</td>
<td>{% if row.at_bound %}<b>{{ row.at_bound | join('; ') }}</b>; {% endif %}{% if row.estimate_linear %}{{ row.estimate_linear | parameter_text }}{% if row.checked is defined %} ({{ 'checked by a run' if row.checked else 'not checked: closes under a quarter of the excess' }}){% endif %}{% endif %}{% if row.estimate_secant %}; secant step {{ row.estimate_secant | parameter_text }}{% endif %}</td></tr>{% endfor %}</table>
{% if r.rounds and r.rounds[0].contenders %}<p>Then each contender was fitted in full, and the largest fitted ΔBIC among those told from none was named:
{% for c in r.rounds[0].contenders %}{{ c.effect }} ({{ c.fitted | parameter_text }}, ΔBIC {{ '%.1f' % c.delta_bic_fitted }}{% if c.told_from_none == false %}, within its decision level{% endif %}){% if not loop.last %}; {% endif %}{% endfor %}.</p>{% endif %}
{% if r.rounds and r.rounds[0].gated_first %}<p>{{ r.rounds[0].gated_first.effect }} was fitted first, at {{ r.rounds[0].gated_first.fitted | parameter_text }}: within its decision level, so the runner-up was fitted.</p>{% endif %}
{% if r.rounds and r.rounds[0].not_applicable %}<p>Not applicable:
{% for k, v in r.rounds[0].not_applicable.items() %}{{ k }} ({{ v }}){% if not loop.last %}; {% endif %}{% endfor %}.</p>{% endif %}
<p>Noise: {% for k, v in r.noise.items() %}{{ k }}: {{ v }}{% if not loop.last %}; {% endif %}{% endfor %}.{% if r.noise_model and r.noise_model.specimen_scatter %}
{% if r.model == 'pile' %}Plus the model's site-to-site scatter (site seeds {{ r.noise_model.specimen_scatter.seeds | join(', ') }}, each a specimen of the site here):
{{ r.noise_model.specimen_scatter.what }}, × {{ '%.2f' % r.noise_model.specimen_scatter.scale }}
(the field piles stand in one real site, never the model's){% else %}Plus the model's specimen-to-specimen scatter: {{ r.noise_model.specimen_scatter.what }}, × {{ '%.2f' % r.noise_model.specimen_scatter.scale }}
(a measured specimen is never the model's own){% endif %}; χ² is rᵀΣ⁻¹r with those correlations.{% endif %}
Significance: p &lt; {{ r.alpha }} ({{ (r.noise_model or {}).test or 'χ²' }}, Bonferroni over segments); an effect is added at
ΔBIC &gt; {{ r.bic_threshold }}{% if r.noise_rule == 'replicates' %} and only once its fit passes its own test (its decision level; an effect at its detection limit passes it 90 % of the time){% endif %}.</p>
{% if r.detection_limits %}<p><b>What these data can tell from none.</b> Within the noise is not
"no effect". Each candidate alone would most likely ({{ '%.0f' % (100 * r.detection_limits.power) }} %) be told from none from the value below
({{ r.detection_limits.against }}; the larger of the omnibus test's limit and that of a test of its own amplitude, whose spread holds a change of specimen;
linearised from one probe run per side, and for a lab model followed along its measured response; the power averaged over the scatter of the estimated noise level); nearer "off" it most likely passes as noise.</p>
<ul class="small">{% for row in r.detection_limits.rows %}<li>{{ row | limit_text }}</li>{% endfor %}</ul>{% endif %}
<p><b>Where the gap comes from</b> (share of the χ² before, by segment):</p>
<table><tr><th>segment</th><th>points</th><th>share of χ²</th><th>direction</th></tr>
{% for s in shares.rows %}<tr><td>{{ s.label }}</td><td>{{ s.points }}</td><td>{{ '%.0f' % (100 * s.share) }} %</td><td>{{ s.direction }}</td></tr>{% endfor %}</table>
{% if shares.without_peak %}<p>The segment holding the 2 m peak ({{ shares.without_peak.segments | join('; ') }}) carries
{{ '%.0f' % (100 * shares.without_peak.share) }} % of the χ²; without it the gap is
{{ '%.2f' % shares.without_peak.rms_z }} (RMS standardised residual over {{ shares.without_peak.points }} points).</p>{% endif %}
{% if parts %}<p><b>The gap, part by part</b> (each part's best candidate alone, as a share of
the χ² beyond the noise; shares of two parts do not add up):</p>
<table><tr><th>part</th><th>best candidate</th><th>closes</th><th>others in the part</th></tr>
{% for p in parts %}<tr><td>{{ p.label }}</td><td>{{ p | part_sentence }}</td>
<td>{% if p.closes_excess is not none %}{{ '%.0f' % (100 * p.closes_excess) }} %{% elif p.chi2_share is defined and p.chi2_share is not none %}{{ '%.0f' % (100 * p.chi2_share) }} % of {{ 'the diagonal-noise ' if p.part == 'site' else '' }}χ²{% else %}—{% endif %}</td>
<td>{{ p | others_text }}</td></tr>{% endfor %}</table>{% endif %}
<p><b>What to do next.</b> {{ next_step }}</p>
<figure><img src="{{ curves }}" alt="curves {{ slug }}"><figcaption class="small">The measured
curves (mean ± 2 SE of the replicates) beside the model before and after each added or
nearest effect.</figcaption></figure>
<figure><img src="{{ gaps }}" alt="gaps {{ slug }}"><figcaption class="small">The gap per
segment before and after (1 = the noise level; * significant before).</figcaption></figure>
</section>
"""


def render_section(result: dict, curves_png: str, gaps_png: str, title: str, slug: str,
                   note: str = "") -> str:
    """The HTML section; ``note`` (trusted HTML) says where a shipped diagnosis came from."""
    from jinja2 import Environment

    env = Environment(autoescape=True)
    env.filters["parameter_text"] = parameter_text
    env.filters["limit_text"] = describe_limit
    env.filters["part_sentence"] = part_sentence
    env.filters["others_text"] = others_text
    return env.from_string(SECTION).render(r=result, curves=curves_png, gaps=gaps_png,
                                           title=title, slug=slug, note=note,
                                           next_step=next_step(result),
                                           shares=segment_shares(result),
                                           parts=gap_by_part(result))


def next_step(result: dict) -> str:
    """What a user would do after this verdict."""
    bound = [b for e in result.get("named_effects", []) for b in e.get("at_bound") or []]
    if bound and any(e.get("widened") for e in result.get("named_effects", [])):
        return ("The named effect was widened once to its physical limit and still ends on it ("
                + "; ".join(bound) + "): it is standing in for something larger than it can "
                "be. Read it as a direction, not a size.")
    if bound:
        return ("The named effect sits at the edge of its range (" + "; ".join(bound)
                + "): widen the range once, up to its physical limit, and rerun; if it keeps "
                "running to the edge, the effect is standing in for something else.")
    if result.get("found") and result.get("gap_after", {}).get("p_value", 1) < 0.05:
        return ("An effect closes part of the gap, not all: run another round "
                "(--rounds), and check the calibration of the layers where the residual "
                "segments lie.")
    if result.get("found"):
        return ("The named effect explains the gap within the noise: switch it on for the "
                "runs you report (its parameter is above), and say so.")
    if result.get("gap_before", {}).get("p_value", 1) >= 0.05:
        return "Nothing to do: model and measurement agree within the noise."
    edge = [f"{row['name']} ({'; '.join(row['at_bound'])})" for row in
            (result.get("ranking") or [])[:2] if row.get("at_bound")]
    if edge:
        return ("No candidate explains the gap, and the nearest run to the edge of their "
                "ranges: " + ", ".join(edge) + ". Widen such a range once, up to its "
                "physical limit, and rerun; if the gap still does not close, revisit the "
                "calibration of the layers the disagreeing segments lie in, or check the "
                "record itself.")
    return ("No candidate explains the gap. Revisit the calibration of the layers the "
            "disagreeing segments lie in, check the record itself (see the plausibility of "
            "the field values), or add a candidate effect to the registry.")


PAGE = """<!doctype html><html><head><meta charset="utf-8"><title>{{ title }}</title>
<style>body{font-family:sans-serif;max-width:1100px;margin:auto}img{max-width:100%}
table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #ccc;padding:2px 6px}
</style></head><body>{{ body | safe }}</body></html>"""


def render_page(section_html: str, title: str) -> str:
    from jinja2 import Environment
    return Environment(autoescape=True).from_string(PAGE).render(body=section_html, title=title)
