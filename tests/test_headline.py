"""The headline check: a learned policy against both classical rows, paired, in two windows."""

import numpy as np
import pytest

from softarm_gym.evaluation import headline


def _summary(errors: dict[str, dict[str, list[float]]]) -> dict:
    """A summary as ``evaluate`` builds it, from per-policy errors (the same list for both windows)."""
    out = {}
    for split in headline.SPLITS:
        rows = {}
        for policy, e in errors[split].items():
            rows[policy] = {w: headline.mean_interval(e[w]) for w in ("6th", "10th")}
            for base in ("classical", "paper"):
                if policy != base:
                    rows[policy][f"vs {base}"] = {
                        w: headline.paired_interval(e[w], errors[split][base][w]) for w in ("6th", "10th")
                    }
        out[split] = {"cases": 40, "policies": rows}
    return out


def _errors(rng, classical, paper, learned):
    def draw(mean):
        values = list(mean + 0.02 * rng.standard_normal(40))
        return {"6th": values, "10th": values}

    return {
        split: {"classical": draw(classical), "paper": draw(paper), "mine": draw(learned)} for split in headline.SPLITS
    }


def test_the_verdict_needs_every_bar_in_both_windows():
    rng = np.random.default_rng(0)
    good = _errors(rng, 0.4, 0.9, 0.2)
    good["ideal"] = {
        "classical": {"6th": [0.04] * 8, "10th": [0.03] * 8},
        "paper": {"6th": [0.6] * 8, "10th": [0.1] * 8},
        "mine": {"6th": [0.08] * 8, "10th": [0.05] * 8},
    }
    v = headline.verdict(_summary(good))
    assert v["policy"] == "mine" and v["met"], v
    tie = _errors(rng, 0.4, 0.9, 0.4)  # as good as the tuned stack: not better
    v = headline.verdict(_summary(tie))
    assert not v["met"] and not v["checks"]["shifted"]["6th vs classical"] and v["checks"]["shifted"]["6th vs paper"]
    good["ideal"]["mine"] = {"6th": [0.2] * 8, "10th": [0.2] * 8}  # loses 0.16 cm on the ideal arm
    v = headline.verdict(_summary(good))
    assert not v["met"] and v["checks"]["ideal"]["6th_gap_cm"] == pytest.approx(0.16)


def test_the_cases_are_fixed_and_the_held_out_arms_are_their_own():
    from softarm_gym.evaluation.classical_eval import HELDOUT_STREAM
    from softarm_gym.evaluation.suite import shifted_rigs

    shifted = headline.cases("shifted")
    assert len(shifted) == 240 and len({seed for _, seed in shifted}) == 240
    assert shifted == headline.cases("shifted")
    held = headline.cases("heldout")
    assert len(held) == 80 and headline.HEADLINE_STREAM != HELDOUT_STREAM
    assert not {id(a) for a, _ in held} & {id(r) for r in shifted_rigs()}
    assert all(arm is None for arm, _ in headline.cases("ideal"))
    with pytest.raises(ValueError, match="split must be one of"):
        headline.cases("mars")


def test_a_split_runs_the_classical_controller_from_rest():
    errors = headline.run_split("classical", "ideal", quick=True)
    assert set(errors) == {"6th", "10th"} and len(errors["6th"]) == 4
    assert max(errors["10th"]) < 0.2  # the tuned stack settles on the ideal arm (docs/control.md: 0.03 cm)


def test_the_command_writes_its_table_and_result(tmp_path, capsys):
    import json

    assert headline.main(["--policies", "classical", "paper", "--splits", "tuning_ideal", "--quick",
                          "--workers", "1", "--out", str(tmp_path)]) == 0  # fmt: skip
    result = json.loads((tmp_path / "headline.json").read_text())
    assert set(result["raw"]["paper"]["tuning_ideal"]) == {"6th", "10th"}
    assert result["verdict"]["policy"] is None  # no learned policy: nothing to judge
    table = (tmp_path / "headline.md").read_text()
    assert "| paper |" in table and "tuning_ideal (8 cases)" in table
    assert "wall time" in capsys.readouterr().out
