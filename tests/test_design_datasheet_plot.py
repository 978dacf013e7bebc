"""The datasheet figure's content (twin.design.datasheet_plot): its data and the artists
drawn from it (not pixels): bars from 0 on linear axes, a label per bar, a legend entry per
bar kind, no row left empty, resolution/GII/workspace in the table."""

import numpy as np
import pytest

from twin.design import datasheet, datasheet_plot


@pytest.fixture(scope="module")
def report():
    return datasheet.report(n=2)


def test_plot_data_is_the_report_with_no_empty_row(report):
    data = datasheet_plot.plot_data(report)
    kinds = {k for k, _, _ in datasheet_plot.KINDS}
    used = set()
    for panel in ("force", "torque"):
        for row in data[panel]:
            assert row["bars"] or row["note"], f"{panel}: empty row {row['label']!r}"
            used |= {k for k, _ in row["bars"]}
            assert all(v > 0 for _, v in row["bars"])
    assert used == kinds  # every kind drawn somewhere; the legend lists exactly these
    ours = dict(data["force"][0]["bars"])
    assert ours == {"continuous": report["force"]["continuous"],
                    "peak": report["force"]["peak"],
                    "drives": report["through_drives"]["force"]}
    about, perp = (dict(r["bars"]) for r in data["torque"][:2])
    assert about["peak"] == pytest.approx(1000 * report["torque"]["peak"])
    assert perp["continuous"] == pytest.approx(1000 * report["torque"]["transverse_continuous"])
    # The reference rows, in order, with their published values (torque in mN m).
    refs = report["rows"][1:]
    assert [r["label"] for r in data["force"][1:]] == [r["device"] for r in refs]
    for r, frow, trow in zip(refs, data["force"][1:], data["torque"][2:], strict=True):
        assert frow["bars"] == [("published", r["force"])]
        if r["torque"] is None:  # omega.6: CHAI3D's max torque 0, rotations sensed only
            assert trow["bars"] == [] and trow["note"] == datasheet_plot.NO_TORQUE
        else:
            assert trow["bars"] == [("published", pytest.approx(1000 * r["torque"]))]
    assert any(r["torque"] is None for r in refs)  # the case above is exercised


def test_figure_bars_from_zero_labelled_with_a_legend(report):
    data = datasheet_plot.plot_data(report)
    fig = datasheet_plot.figure(report)
    bar_axes = [ax for ax in fig.axes if ax.patches]
    assert len(bar_axes) == 2
    for ax, panel in zip(bar_axes, ("force", "torque"), strict=True):
        assert ax.get_xscale() == "linear" and ax.get_xlim()[0] == 0.0
        values = [v for row in data[panel] for _, v in row["bars"]]
        widths = [p.get_width() for p in ax.patches]
        assert [p.get_x() for p in ax.patches] == [0.0] * len(values)  # from the origin
        np.testing.assert_allclose(widths, values)
        assert ax.get_xlim()[1] > max(values)  # no bar cut off
        texts = [t.get_text() for t in ax.texts]
        for v in values:
            assert f"{v:.3g}" in texts
        for row in data[panel]:
            if row["note"]:
                assert row["note"] in texts
    legend = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert legend == [label for _, label, _ in datasheet_plot.KINDS]
    cells = [c.get_text().get_text() for ax in fig.axes for tab in ax.tables
             for c in tab.get_celld().values()]
    res = report["resolution"]
    assert any(f"{1000 * res['position']:.2f} mm worst" in c for c in cells)
    assert any(f"{report['isotropy']['force_gii']:.3f}" in c for c in cells)
    box = report["sample"]["box_size"]
    assert any(" x ".join(f"{1000 * v:.0f}" for v in box) in c for c in cells)


def test_save_writes_the_png(report, tmp_path):
    from PIL import Image

    (path,) = datasheet_plot.save(report, tmp_path / "d")
    assert path.endswith("datasheet.png")
    img = np.asarray(Image.open(path).convert("RGB"))
    assert img.shape[0] > 400 and img.shape[1] > 800
