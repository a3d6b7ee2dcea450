"""chac.tools.stats's comparison of two configurations (intervals, probability of improvement,
power) and the verdict table that `chac report --verdict` prints, on runs made up here."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from chac.cli import main
from chac.tools.results import Arm, Run, VerdictRow, at_budget, curve, difference_cell, verdict_table
from chac.tools.stats import (
    POWER_GRID,
    Interval,
    bootstrap_ci,
    bootstrap_coverage,
    compare,
    decision_power,
    difference_ci,
    difference_interval,
    iqm,
    iqm_interval,
    probability_of_improvement,
    seed_pair_range_coverage,
    seeds_for_power,
)

AHEAD = [0.0, 0.6, 0.52, 0.8, 0.72]  # five seeds of one configuration
BEHIND = [0.68, 0.0, 0.24, 0.24, 0.56]  # and of another: ahead by 0.27 (IQM), not decided


def test_probability_of_improvement_counts_wins_and_half_the_ties():
    assert probability_of_improvement([1.0, 0.0], [0.0]) == pytest.approx(0.75)  # a win and a tie
    assert probability_of_improvement([0.9] * 3, [0.1, 0.2]) == 1.0
    assert probability_of_improvement([0.1, 0.2], [0.9] * 3) == 0.0
    x, y = np.array(AHEAD), np.array(BEHIND)
    assert probability_of_improvement(x, y) + probability_of_improvement(y, x) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        probability_of_improvement([], [0.5])


def test_under_five_seeds_the_intervals_are_ranges_and_say_so():
    assert iqm_interval([0.2, 0.9, 0.5]) == Interval(0.2, 0.9, "range")
    assert iqm_interval(AHEAD) == Interval(*bootstrap_ci(AHEAD), "ci")
    # Every pair of a treatment and a baseline seed: the largest and smallest difference.
    assert difference_interval([0.5, 0.9], [0.1, 0.4, 0.2]) == Interval(
        pytest.approx(0.1), pytest.approx(0.8), "pairs"
    )
    assert difference_interval(AHEAD, BEHIND) == Interval(*difference_ci(AHEAD, BEHIND), "ci")
    assert difference_interval(AHEAD, BEHIND[:4]).kind == "pairs"  # the smaller one decides
    assert Interval(0.1, 0.8, "pairs").sign == 1 and Interval(-0.8, -0.1, "ci").sign == -1
    assert Interval(-0.1, 0.8, "ci").sign == 0 and Interval(0.0, 0.8, "pairs").sign == 0
    with pytest.raises(ValueError):
        iqm_interval([])


def test_power_is_seeded_and_follows_the_evidence():
    assert decision_power(AHEAD, BEHIND, 10) == decision_power(AHEAD, BEHIND, 10)  # seeded
    assert decision_power([1.0, 0.9], [0.0, 0.1], 5) == 1.0  # far apart: every experiment decides
    assert decision_power(BEHIND, BEHIND, 50) == 0.0  # equal IQMs: no sign to decide
    assert decision_power(AHEAD, BEHIND, 5) < decision_power(AHEAD, BEHIND, 60)


def test_seeds_for_power_is_the_first_grid_size_with_80_percent():
    assert seeds_for_power([1.0, 0.9], [0.0, 0.1]) == POWER_GRID[0]
    assert seeds_for_power(BEHIND, BEHIND) is None
    assert seeds_for_power([0.5, 0.52], [0.5, 0.51, 0.0, 1.0]) is None  # beyond the grid's largest
    n = seeds_for_power(AHEAD, BEHIND)
    assert n in POWER_GRID[1:]
    assert decision_power(AHEAD, BEHIND, n) >= 0.8
    assert decision_power(AHEAD, BEHIND, POWER_GRID[POWER_GRID.index(n) - 1]) < 0.8


def test_compare_gives_the_verdict_of_its_interval():
    c = compare(AHEAD, BEHIND)
    assert c.difference == pytest.approx(iqm(AHEAD) - iqm(BEHIND))
    assert c.interval.kind == "ci" and c.verdict == "not decided"
    assert compare([0.9, 1.0, 0.95], [0.1, 0.2, 0.0]).verdict == "better"
    assert compare([0.1, 0.2, 0.0], [0.9, 1.0, 0.95]).verdict == "worse"
    # One seed above five: every pair favours it, which one time in three happens by chance.
    assert compare([0.8], [0.3, 0.35, 0.2, 0.4, 0.1]).verdict == "not decided (under 3 seeds)"
    assert compare([0.9], [0.1, 0.2]).seeds_needed is None  # one run: nothing to resample


def test_bootstrap_coverage_falls_short_of_95_percent_at_few_seeds():
    # At 3 runs the percentile interval is their range: P(min < median < max) = 1 - 2 / 2**3.
    assert bootstrap_coverage(3) == pytest.approx(0.75, abs=0.03)
    assert 0.8 < bootstrap_coverage(5) < 0.94
    assert bootstrap_coverage(5) == bootstrap_coverage(5)


@pytest.mark.parametrize("n, m", [(3, 3), (2, 4), (1, 5)])
def test_the_seed_pair_range_covers_a_shift_as_often_as_its_formula_says(n, m):
    # Simulated: normal runs, the treatment's shifted by 0.7; the interval is difference_interval's.
    rng = np.random.default_rng(1)
    trials = 4000
    hits = 0
    for _ in range(trials):
        i = difference_interval(rng.standard_normal(n) + 0.7, rng.standard_normal(m))
        assert i.kind == "pairs"
        hits += i.low <= 0.7 <= i.high
    assert hits / trials == pytest.approx(seed_pair_range_coverage(n, m), abs=0.015)
    assert seed_pair_range_coverage(3, 3) == pytest.approx(0.9)


def _run(success: list[float], early_stop: bool = False, seed: int = 0, tmp: Path | None = None) -> Run:
    path = Path("nowhere")
    if tmp is not None:
        path = tmp / f"run{seed}"
        path.mkdir()
        (path / "finished.json").write_text(
            json.dumps({"epochs": len(success), "early_stop": early_stop, "test_success": success[-1]})
        )
    return Run(path, {"seed": seed}, [{"test/success": s} for s in success])


def test_curve_carries_an_early_stop_and_at_budget_keeps_the_runs_that_got_there(tmp_path):
    stopped = _run([0.5, 1.0], early_stop=True, seed=0, tmp=tmp_path)
    short = _run([0.1, 0.2], seed=1, tmp=tmp_path)
    long = _run([0.1, 0.2, 0.3, 0.4, 0.5], seed=2, tmp=tmp_path)
    assert curve(stopped, 4) == [0.5, 1.0, 1.0, 1.0] and curve(short, 4) == [0.1, 0.2]
    done, running = at_budget([long, short, stopped], 4)
    assert [r.config["seed"] for r in done] == [0, 2] and running == [short]
    assert [row["test/success"] for row in done[1].rows] == [0.1, 0.2, 0.3, 0.4]  # cut at the budget
    assert len(long.rows) == 5  # the run itself is left whole
    arm = Arm.of("x", done, 4)
    assert arm.finals == [1.0, 0.4] and arm.aucs == pytest.approx([0.875, 0.25])
    arm.planned = 5
    assert arm.seeds_cell() == "2 of 5"


def test_the_verdict_table_has_a_row_per_treatment():
    base = Arm("HAC", [0, 1, 2], [0.0, 0.1, 0.2], [0.0, 0.1, 0.1])
    ahead = Arm("CHAC eta 0.5", [0, 1, 2], [0.7, 0.8, 0.9], [0.5, 0.6, 0.6])
    single = Arm("CHAC eta 0.25", [0], [0.5], [0.5])
    table = verdict_table([VerdictRow("Task", base, ahead, note="a note"), VerdictRow("Task", base, single)])
    header, rule, first, second = table.splitlines()
    assert header.count("|") == rule.count("|") == first.count("|") == second.count("|") == 13
    cells = [c.strip() for c in first.strip("|").split("|")]
    assert cells[:7] == ["Task", "CHAC eta 0.5", "3, 3", "0.10, 0.10", "0.07", "0.80, 0.80", "0.57"]
    assert cells[7] == "+0.70, seed pairs +0.50 to +0.90" and cells[9] == "1.00"
    assert cells[10] == str(POWER_GRID[0]) and cells[11] == "better; a note"
    assert second.split(" | ")[-2] == "-"  # one seed: no power to estimate


def _fake(root: Path, name: str, eta: float, seed: int, success: list[float]) -> Path:
    run = root / name
    run.mkdir(parents=True)
    epochs = len(success)  # finished: report leaves unfinished runs out
    (run / "config.toml").write_text(f'[train]\nenv = "E"\neta = {eta}\nseed = {seed}\nepochs = {epochs}\n')
    with open(run / "progress.csv", "w") as f:
        f.write("epoch,episodes,env_steps,wall_time,train/success,test/success\n")
        for i, s in enumerate(success, 1):
            f.write(f"{i},{i * 10},{i * 100},{i},0,{s}\n")
    record = {"epochs": epochs, "early_stop": False, "test_success": success[-1]}
    (run / "finished.json").write_text(json.dumps(record))
    return run


def test_report_verdict_prints_the_table_for_a_set_of_runs(tmp_path, capsys):
    for seed, (h, c) in enumerate(zip(BEHIND, AHEAD, strict=True)):
        _fake(tmp_path, f"h{seed}", 1.0, seed, [0.0, h])
        _fake(tmp_path, f"c{seed}", 0.5, seed, [0.0, c])
    assert main(["report", str(tmp_path), "--verdict"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "test/success on E: each configuration against HAC (eta 1), 2 epochs"
    row = [c.strip() for c in lines[-1].strip("|").split("|")]
    assert row[:3] == ["E", "CHAC (eta 0.5)", "5, 5"] and row[7].startswith("+0.27, 95% CI -0.2")
    assert row[-1] == "not decided"
    # The plain report is unchanged by the option's existence.
    assert main(["report", str(tmp_path)]) == 0
    assert "IQM difference from HAC (eta 1)" in capsys.readouterr().out


def test_report_verdict_errors_are_one_line(tmp_path, capsys):
    _fake(tmp_path, "c0", 0.5, 0, [0.2])
    _fake(tmp_path, "c1", 0.25, 0, [0.3])
    assert main(["report", str(tmp_path), "--verdict"]) == 2
    assert "no HAC (eta 1); name one with --baseline" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "c0"), "--verdict", "--baseline", "E"]) == 2  # one run: one group
    assert "needs a configuration besides the baseline 'E'" in capsys.readouterr().err
    assert main(["report", str(tmp_path), "--verdict", "--baseline", "CHAC (eta 0.5)"]) == 0
    assert "| baseline final" in capsys.readouterr().out.replace(
        "seeds (baseline, other) | baseline", "| baseline"
    )


def test_a_decided_interval_never_prints_a_bound_of_zero():
    decided = Interval(low=0.0044, high=0.89, kind="ci")
    assert decided.sign == 1
    assert difference_cell(0.45, decided) == "+0.45, 95% CI +0.004 to +0.89"
    assert difference_cell(0.0, Interval(low=0.0, high=0.24, kind="ci")) == "0.00, 95% CI 0.00 to +0.24"
    assert difference_cell(-0.05, Interval(-0.12, 0.04, "pairs")) == "-0.05, seed pairs -0.12 to +0.04"
