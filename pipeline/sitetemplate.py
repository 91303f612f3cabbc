"""``jackdem site new DIR``: a template site folder that passes ``jackdem site check``.

The template is a made-up three-layer site with one condition (not a real place): edit
its layer table and site.toml, then ``jackdem run --site DIR --preset test``.
"""
from __future__ import annotations

from pathlib import Path

from .io import write_text

TEMPLATE_LAYERS = """\
id,key,name,thickness_min_m,thickness_max_m,bearing_capacity_kPa,unit_weight_kN_m3,c_kPa,phi_deg,es_MPa,contact_model
1,topsoil,Topsoil (template: replace with your borehole log),0.3,1.0,90,16.5,8,16,5.0,linear_contact_bond
2,loose_sand,Loose sand (template),0.5,3.0,150,18.0,,27,15.0,linear
3,dense_sand,Dense sand (template),1.0,8.0,260,19.5,,32,30.0,linear
"""

TEMPLATE_TOML = """\
# A jackdem site (docs/site-format.md). Units: m, kPa, kN/m3, degrees, MPa, m/s.
format = "jackdem.site/1"
name = "my site"
description = "a template written by `jackdem site new`: replace every value"
source = "where the numbers come from (boreholes, lab reports, a paper)"
piles_per_condition = 3

[files]
layers = "soil_layers.csv"            # Table 1: one row per layer (columns as shown)
# records = "piles/curves.csv"        # field records: pile,condition,depth_m,total_kN,provenance
# key_points = "piles/key_points.csv" # reported facts: pile,condition,event,depth_m,value,unit,quote
# published_parameters = "table2.csv" # micro-parameters of an earlier PFC calibration

[pile]
material = "steel pipe"
outer_diameter_m = 0.219
wall_thickness_m = 0.008
section_length_m = 3.0
field_speed_m_per_s = 0.01        # the field's jacking speed, for the record
recording_interval_m = 0.2

# optional, per layer: colour, typical cone resistance (plausibility check), disc radii
[layers.topsoil]
colour = "#8e6e53"
typical_qc_MPa = [0.5, 2.0]

[layers.loose_sand]
colour = "#f4d03f"
typical_qc_MPa = [2.0, 6.0]

[layers.dense_sand]
colour = "#c0392b"
typical_qc_MPa = [10.0, 25.0]

# one table per condition (its name becomes a folder name); layers top down, no gaps
[conditions.main]
source = "borehole BH1"

[[conditions.main.layers]]
key = "topsoil"
top_m = 0.0
bottom_m = 0.6

[[conditions.main.layers]]
key = "loose_sand"
top_m = 0.6
bottom_m = 3.0

[[conditions.main.layers]]
key = "dense_sand"
top_m = 3.0
bottom_m = 10.0

# what the report checks the runs against (all optional)
[conditions.main.expect]
jump_at_top_of = "dense_sand"
jump_range = [0.05, 0.30]
jump_quote = "resistance rises as the tip enters the dense sand"
"""


def write_template(folder) -> Path:
    """Write the template into ``folder`` (new, or empty); refuses to overwrite."""
    folder = Path(folder)
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise FileExistsError(f"jackdem site new {folder}: the folder exists and is not "
                              "empty; name a new folder")
    folder.mkdir(parents=True, exist_ok=True)
    write_text(folder / "soil_layers.csv", TEMPLATE_LAYERS)
    write_text(folder / "site.toml", TEMPLATE_TOML)
    return folder
