"""Parameter files drawn from each calibrated layer's ridge (calib.ridge), for pile runs
that carry the calibration's spread (issue 44).

From a calibration folder (``table2.json`` with each layer's ``calibrated_<layer>.json``
and history) every layer's surrogates are refitted as its calibration left them (its
own history and the pooled histories it recorded as its prior), and ``n`` micro-parameter
sets consistent with the layer's Table 1 targets are drawn (draw 0: the calibrated
answer). Draw k of every layer goes into ``draw_<k>.json``, a parameter file every
command reads (``--params``); ``draws.json`` says what each draw is and where it came
from. Layers are drawn independently: a pile run with ``draw_<k>.json`` is one joint draw.
"""
from __future__ import annotations

from pathlib import Path

from jackdem.calib.calibrate import Calibration, CalibrationConfig, History
from jackdem.calib.prior import load_prior
from jackdem.calib.ridge import RIDGE_FRACTION, ridge_draws
from jackdem.dem.kit.provenance import provenance
from jackdem.dem.kit.read import read_json

from ..io import recorded_path, write_json


def draw_parameter_files(calibration: Path, n: int, out: Path, seed: int = 0,
                         fraction: float = RIDGE_FRACTION) -> dict:
    """Write ``draw_0.json`` … ``draw_<n-1>.json`` and ``draws.json`` into ``out``."""
    calibration = Path(calibration)
    table = read_json(calibration / "table2.json", "a calibration table (table2.json)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    layers, files = {}, []
    for key in table["layers"]:
        doc = read_json(calibration / f"calibrated_{key}.json", "a calibrated layer file")
        history = calibration / doc["history"]
        header = History(history).load(keep_aside=False)[0]
        config = CalibrationConfig.from_dict(header["config"])
        # the pooled histories this layer's calibration recorded as its prior
        used = [calibration / Path(str(s["file"])).name
                for s in (header.get("prior") or {}).get("sources", []) if s.get("used")]
        prior = load_prior([p for p in used if p.is_file()], config)
        cal = Calibration(config, None, history, None, prior=prior)
        model, u = cal.surrogates()
        answer = {name: doc["layers"][key][name] for name in config.space.names}
        draws = ridge_draws(model, config.space, answer, n, evaluated_u=u, seed=seed,
                            fraction=fraction)
        layers[key] = {**draws.to_dict(), "base": doc["layers"][key]}
    count = min(len(v["points"]) for v in layers.values())
    for k in range(count):
        params = {key: {**v["base"], **v["points"][k]} for key, v in layers.items()}
        name = f"draw_{k}.json"
        write_json(out / name, {"units": "SI", "layers": params, "draw": k,
                                "calibration": recorded_path(calibration / "table2.json", out),
                                "protocol": table.get("protocol")})
        files.append(name)
    summary = {"draws": count, "requested": n, "files": files, "seed": seed,
               "layers": {k: {x: v[x] for x in v if x != "base"} for k, v in layers.items()},
               "calibration": recorded_path(calibration / "table2.json", out),
               **provenance()}
    write_json(out / "draws.json", summary)
    return summary
