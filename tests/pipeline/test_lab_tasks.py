"""A lab model's run split into one task per test gives the curves of one evaluation on
one shared specimen, bit for bit (the shipped diagnoses' stores stay valid), and the
tests of several seeds are put back together seed by seed."""
from __future__ import annotations

import numpy as np
import pytest

from jackdem.calib.executor import SerialExecutor
from jackdem.pipeline.discrepancy.measured import Channel, Measured, lab_channel_name
from jackdem.pipeline.discrepancy.models import (LAB_CURVE_SETTINGS, LabModel, lab_task,
                                                 lab_test_task)
from jackdem.pipeline.soils import layer_parameters, soil_sample

SIGMA3 = (50.0, 100.0)
STAGES = (50.0, 100.0, 200.0)


@pytest.mark.parametrize("layer,effects", [
    ("medium_sand", {"rolling_resistance": {"rr_fric": 0.3}}),
    ("filling_sand", {}),  # bonded: the bonds are installed in each test's own specimen
])
def test_tests_as_tasks_equal_one_evaluation_bit_for_bit(layer, effects):
    params, _ = layer_parameters(layer)
    sample = soil_sample(layer, params, n=120)
    whole = lab_task(sample, LAB_CURVE_SETTINGS, SIGMA3, STAGES, 3, effects, layer)
    parts = {}
    for s3 in SIGMA3:
        parts.update(lab_test_task(sample, LAB_CURVE_SETTINGS, "biaxial", s3, 3, effects, layer))
    parts.update(lab_test_task(sample, LAB_CURVE_SETTINGS, "oedometer", STAGES, 3, effects,
                               layer))
    assert set(parts) == set(whole) and len(whole) == 2 * len(SIGMA3) + 1
    for name, (x, y) in whole.items():
        np.testing.assert_array_equal(parts[name][0], x, err_msg=name)
        np.testing.assert_array_equal(parts[name][1], y, err_msg=name)
    with pytest.raises(ValueError, match="allowed 'biaxial' or 'oedometer'"):
        lab_test_task(sample, LAB_CURVE_SETTINGS, "triaxial", 50.0, 3, effects, layer)


@pytest.mark.slow
def test_a_models_tasks_are_put_back_together_seed_by_seed():
    params, _ = layer_parameters("medium_sand")
    sample = soil_sample("medium_sand", params, n=120)
    grid = np.array([0.005, 0.01, 0.02])
    channels = [Channel(name=lab_channel_name("biaxial", s, "q_kPa"), x=grid,
                        y=np.ones((1, 3)), x_name="axial_strain", quantity="q_kPa",
                        test="biaxial", sigma3_kPa=s)
                for s in SIGMA3]
    measured = Measured(model="lab", channels=channels, source="test")
    model = LabModel("medium_sand", sample, SIGMA3, (), seeds=(1, 2), keep_seeds=True)
    assert model.tests() == [("biaxial", 50.0), ("biaxial", 100.0)]
    raws = [f.result() for f in model.submit(SerialExecutor(), {})]
    assert len(raws) == 4  # two seeds × two tests, no oedometer stages measured
    curves = model.on_grid(raws, measured)
    for seed_index, seed in enumerate((1, 2)):
        alone = LabModel("medium_sand", sample, SIGMA3, (), seeds=(seed,))
        one = alone.on_grid([f.result() for f in alone.submit(SerialExecutor(), {})], measured)
        for c in channels:
            np.testing.assert_array_equal(curves[c.name][seed_index], one[c.name])
    with pytest.raises(ValueError, match="not whole evaluations"):
        model.on_grid(raws[:3], measured)
