"""Fig. 3 and Fig. 8 plots: files written, figures closed."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from controllers.feasible import FeasibleRegion
from controllers.planning import segment
from controllers.references import PaperReference
from welch_sim.plots_planning import plot_feasible_region, plot_segmented_reference

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_plots_write_pngs_and_close_their_figures(tmp_path):
    region = FeasibleRegion.compute(n_psi=36, n_sz=21)
    ref = PaperReference()
    seg = segment(ref, region.mean_stride)
    before = len(plt.get_fignums())
    f3 = plot_feasible_region(region, tmp_path / "sub" / "fig3.png")
    actual = ref.pose(np.linspace(0, 50, 200)) + np.array([0.0, 0.05, 0.0])
    f8 = plot_segmented_reference(ref, seg, tmp_path / "fig8.png", actual=actual)
    f8b = plot_segmented_reference(ref, seg, tmp_path / "fig8b.png")
    for f in (f3, f8, f8b):
        assert f.read_bytes()[:8] == PNG_MAGIC
        assert f.stat().st_size > 10_000
    assert len(plt.get_fignums()) == before
