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


KEYS = {"6th", "10th", "floor", "settle 0.5", "settle 0.25", "settle medium", "integral"}


def test_a_split_runs_the_classical_controller_from_rest():
    errors = headline.run_split("classical", "ideal", quick=True)
    assert set(errors) == KEYS and len(errors["6th"]) == 4
    assert max(errors["10th"]) < 0.2  # the tuned stack settles on the ideal arm (docs/control.md: 0.03 cm)
    # it settles within each tolerance before the end, the tighter one no sooner, and spends error on the way
    assert all(
        0 < a <= b < headline.HORIZON_S for a, b in zip(errors["settle 0.5"], errors["settle 0.25"], strict=True)
    )
    assert all(i > 0 for i in errors["integral"])


def test_the_oracle_step_is_faster_than_any_controller_on_the_ideal_arm():
    """The open-loop step to the calibrated map's values for the target's own curvatures settles within 0.5 cm
    sooner than the tuned stack on every quick ideal case (the plant is faster than the controller on it)."""
    oracle = headline.run_split("oracle-step", "ideal", quick=True)
    classical = headline.run_split("classical", "ideal", quick=True)
    assert all(o < c for o, c in zip(oracle["settle 0.5"], classical["settle 0.5"], strict=True)), (oracle, classical)


def test_settling_summary_censors_rules_out_by_floor_and_pairs():
    raw = {
        "classical": {"floor": [0.1, 0.1, 0.3, 0.1], "integral": [1.0] * 4, "10th": [0.2, 0.2, 0.3, 0.2]},
        "mine": {"floor": [0.1, 0.1, 0.3, 0.1], "integral": [0.5] * 4, "10th": [0.21, 0.2, 0.3, 0.2]},
    }
    for policy, times in (("classical", [3.0, 4.0, 9.0, np.inf]), ("mine", [2.0, 3.0, np.inf, 5.0])):
        for key in headline.SETTLE_KEYS:
            raw[policy]["settle 0.25"] = times
            raw[policy].setdefault(key, times)
    raw = {p: {"heldout": r} for p, r in raw.items()}
    arms = [0, 1, 2, 3]
    s = headline.settling_summary(raw, "mine", "heldout", arms, ["classical", "mine"])["settle 0.25"]
    assert s["cases"] == 3 and s["ruled_out_by_floor"] == 1  # the floor 0.3 cm is above 0.25 cm: counted apart
    assert s["settled"] == 1.0 and s["median_s"] == 3.0 and s["by_second"][:5] == [0, 1 / 3, 2 / 3, 2 / 3, 1.0]
    assert s["restricted_mean_s"][0] == pytest.approx((2 + 3 + 5) / 3)
    assert s["vs classical"][0] == pytest.approx(((2 - 3) + (3 - 4) + (5 - 10)) / 3)  # never settled: 10 s
    ni = headline.noninferiority(raw, "heldout", arms, ["classical", "mine"])
    assert ni["against"] == "classical" and ni["mine"]["paired"][0] == pytest.approx(0.0025)
    assert ni["mine"]["non_inferior"]


def test_the_command_writes_its_table_and_result(tmp_path, capsys):
    import json

    assert headline.main(["--policies", "classical", "paper", "--splits", "tuning_ideal", "--quick",
                          "--workers", "1", "--out", str(tmp_path)]) == 0  # fmt: skip
    result = json.loads((tmp_path / "headline.json").read_text())
    assert set(result["raw"]["paper"]["tuning_ideal"]) == KEYS
    assert result["raw"]["paper"]["tuning_ideal"]["floor"] == [0.0] * 8  # the ideal arm has no registration error
    assert result["verdict"]["policy"] is None  # no learned policy: nothing to judge
    table = (tmp_path / "headline.md").read_text()
    assert "| paper |" in table and "tuning_ideal (8 cases)" in table
    assert "settling within 0.25 cm (8 cases the floor allows, 0 ruled out)" in table
    assert "10th second against classical (the strongest classical row), margin +0.05 cm: paper" in table
    assert "wall time" in capsys.readouterr().out


def test_the_registration_floor_inverts_the_simulators_marker_placement():
    from dataclasses import replace

    from softarm_gym.physics.sim import _place_markers
    from softarm_gym.realism import draw_instance

    rng = np.random.default_rng(3)
    arm = draw_instance(rng, 1.0)
    offsets = tuple(map(tuple, rng.uniform(-2e-3, 2e-3, (7, 2)).tolist()))  # normal components too
    arm = replace(arm, marker_offsets=offsets, mocap_angle=0.03, mocap_offset=(1.5e-3, -0.7e-3))
    base_angle, bends = np.pi / 2, rng.uniform(-0.6, 0.6, 6)
    true_markers, seen = rng.uniform(-0.2, 0.2, (7, 2)), np.empty((7, 2))
    a = arm.mocap_angle
    _place_markers(true_markers, bends, base_angle, np.asarray(offsets), np.cos(a), np.sin(a),
                   np.asarray(arm.mocap_offset), seen)  # fmt: skip
    target = np.array([*seen[-1], base_angle + bends.sum() + a])  # the tip as the mocap sees it, noise-free
    floor = headline.registration_floor(arm, target)
    assert floor == pytest.approx(100 * np.linalg.norm(seen[-1] - true_markers[-1]), rel=1e-12)
    # closed forms: a shift alone is its own length; a rotation alone moves the tip along a chord
    still = replace(arm, marker_offsets=((0.0, 0.0),) * 7, mocap_angle=0.0)
    assert headline.registration_floor(still, target) == pytest.approx(100 * np.hypot(1.5e-3, 0.7e-3))
    turned = replace(still, mocap_offset=(0.0, 0.0), mocap_angle=0.03)
    chord = 2 * np.linalg.norm(target[:2]) * np.sin(0.015)
    assert headline.registration_floor(turned, target) == pytest.approx(100 * chord)


def test_every_policy_meets_the_same_cases_whether_it_calibrates_or_not():
    calibrating = headline.run_split("classical", "shifted", quick=True)["floor"]
    not_calibrating = headline.run_split("paper", "shifted", quick=True)["floor"]
    assert calibrating == not_calibrating and len(set(calibrating)) == 4  # each case its own target


def test_every_classical_stack_meets_the_same_cases_whether_it_calibrates_or_not():
    from softarm_gym.evaluation import classical_eval

    def cases(stack):  # each case's target and the env's generator once the case is reset
        out = []
        for env, _, seed, target in classical_eval.arm_cases(stack, "heldout", quick=True):
            env.reset(seed=seed, options=None if target is None else {"target": target})
            out.append((tuple(env.unwrapped.task.target), str(env.unwrapped.np_random.bit_generator.state)))
        return out

    calibrating, not_calibrating = cases("classical"), cases("paper")
    assert calibrating == not_calibrating and len({t for t, _ in calibrating}) == 4  # random targets, each its own


def test_the_intervals_draw_whole_arms_and_match_the_normal_approximation():
    rng = np.random.default_rng(1)
    arm_effect = np.repeat(rng.normal(0.0, 0.1, 100), 10)  # 100 arms x 10 cases: the arm dominates
    d, zero = arm_effect + rng.normal(0.0, 0.01, 1000), np.zeros(1000)
    arms = np.repeat(np.arange(100), 10)
    mean, low, high = headline.paired_interval(d, zero, groups=arms)
    half = 1.96 * d.reshape(100, 10).mean(axis=1).std() / np.sqrt(100)  # the mean of 100 independent arms
    assert high - mean == pytest.approx(half, rel=0.1) and mean - low == pytest.approx(half, rel=0.1)
    by_case = headline.paired_interval(d, zero)
    assert by_case[2] - by_case[1] < 0.5 * (high - low)  # cases taken as independent: far too narrow
    singletons = -np.arange(1000)  # each case its own arm, labels in any order
    assert headline.paired_interval(d, zero, groups=singletons) == pytest.approx(by_case, rel=1e-9)
    assert headline.case_arms("shifted")[:13] == [0] * 12 + [1] and headline.case_arms("ideal")[:2] == [-1, -2]
