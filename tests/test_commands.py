"""``tfbench fly``, ``tfbench paper`` (a small, fast form) and the figures of :mod:`optimal.plots`."""

from __future__ import annotations

import pytest

import optimal.cli
from baselines.cli import main

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("controller", ["classical", "random"])
def test_fly_prints_the_summary_and_writes_the_plot(controller, tmp_path, capsys):
    plot = tmp_path / "flight.png"
    assert main(["fly", "--scenario", "paper-2", "--controller", controller, "--seed", "3",
                 "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    assert "TerrainFollow-v0 paper-2 on terrain" in out and f"the {controller} controller" in out
    assert "cost" in out and f"wrote {plot}" in out
    assert plot.read_bytes().startswith(PNG)


def test_fly_rejects_an_unknown_environment(capsys):
    assert main(["fly", "--env", "CartPole-v1", "--plot", ""]) == 2
    assert "unknown environment 'CartPole-v1'" in capsys.readouterr().err


def test_paper_writes_the_table_and_every_figure(tmp_path, monkeypatch, capsys):
    # the paper command on three of its nine runs, each cut to a few SQP iterations: the solves
    # do not converge (exit 1, "Failed solves"), the table, the header and the figures of
    # optimal.plots.paper_figures (the TF/min-time pair, PTF, paper-3's two throttle stages) are
    # all written
    real_solve = optimal.cli.solve
    runs = (("paper-3", "tf"), ("paper-3", "min-time"), ("paper-2", "ptf"))
    monkeypatch.setattr(optimal.cli, "PAPER_RUNS", runs)
    monkeypatch.setattr(optimal.cli, "solve", lambda *a, **k: real_solve(*a, **k, maxiter=2))
    assert main(["paper", "--out", str(tmp_path), "--quiet"]) in (0, 1)
    md = (tmp_path / "paper_results.md").read_text()
    assert md.startswith("# Reference optima of the paper cases")
    for case, objective in runs:
        assert f"| {case} | {objective}" in md
    figures = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert figures == ["paper-3_alpha.png", "paper-3_altitude.png", "paper-3_mach_throttle.png",
                       "paper-3_throttle.png", "ptf_altitude_throttle.png"]
    for name in figures:
        assert (tmp_path / "figures" / name).read_bytes().startswith(PNG)
    assert "paper_results.md" not in capsys.readouterr().err


def test_plot_solution_writes_a_png(tmp_path):
    from optimal.plots import plot_solution

    result = optimal.cli.solve("paper-3", "tf", length_scale_ft=1.0, terminal="exact",
                               throttle="bang-bang", maxiter=2, verify=False)
    path = plot_solution(result, tmp_path / "sub" / "solution.png")
    assert (tmp_path / "sub" / "solution.png").read_bytes().startswith(PNG)
    assert str(path).endswith("solution.png")
