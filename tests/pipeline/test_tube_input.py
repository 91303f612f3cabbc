"""Bad input for the 3D pile (issue 43): refused before any sphere is made."""
from dataclasses import replace

import pytest

from jackdem.pipeline.tube.jacking import check_tube_fits
from jackdem.pipeline.tube.site import tube_preset

QUICK = tube_preset("quick3d")


@pytest.mark.parametrize("spec, d_out, d_in, message", [
    (QUICK, 1.2, 1.1, r"container_radius_m = 0.45 m: the tube \(outer diameter 1.2 m\) does "
                      r"not fit"),
    (QUICK, 0.4, 0.38, r"fine_radius_m = 0.16 m: allowed above the tube's outer radius"),
    (replace(QUICK, rmax=0.09, fine_radius_m=0.3, transition_m=0.06), 0.18, 0.164,
     r"rmax = 0.09 m: spheres 0.18 m across are larger than the bore \(0.164 m\)"),
    (QUICK, 0.18, -0.02, r"leaves no bore"),
])
def test_a_tube_that_does_not_fit_is_refused_naming_the_setting(spec, d_out, d_in, message):
    with pytest.raises(ValueError, match=message):
        check_tube_fits(spec, d_out, d_in)


def test_the_shipped_presets_fit_the_papers_pipe():
    for name in ("quick3d", "test3d"):
        check_tube_fits(tube_preset(name), 0.18, 0.164)  # paper Sec. 2.3: 180 mm, 8 mm wall
