"""The ``softarm-gym`` command (also ``python -m softarm_gym``).

Subcommands:

* ``compare``    - the classical baseline vs learned and random policies on the suite (the main job).
* ``benchmark``  - run one policy on the benchmark suite, write JSON/CSV.
* ``reproduce``  - the paper reproduction report (classical baseline, whole suite) into a folder.
* ``train``      - train PPO or SAC (Stable-Baselines3) on an env.
* ``sweep``      - many training runs (seeds x hyperparameter grid) on Ray.
* ``leaderboard`` - algorithms x seeds x tiers x {ideal, rig} trained, scored, aggregated with rliable.
* ``datasets``   - Minari datasets of the classical controller (expert and noisy expert).
* ``bc``         - behaviour cloning from a Minari dataset.
* ``calibrate``  - measure the controller's static map through the backend, write it to a file.
* ``demo``       - a short simulation: the classical baseline reaches target B.
* ``speed``      - the speed benchmark (``bench``: its old name, still accepted).
* ``fit-rig``    - fit the rig preset's free parameters to the paper's Table IV.
* ``excite``     - run the excitation program on the simulator, emulator or rig and log it (MCAP).
* ``sysid``      - fit the simulator to logs: the fitted twin, its uncertainties, a report.
* ``rig-emulator`` - start the jrk/mocap rig emulator on a pseudo-terminal.
* ``mocap-bridge`` - a lab's motion-capture system (motioncapture: Vicon, OptiTrack, ...) to the marker stream.

Each runs from the installed wheel; the scripts in ``baselines/`` and ``train/`` call the
same functions. A mistake in the arguments (an unknown id, a missing or invalid file, a bad value) ends
with one line naming it and exit code 2; ``--debug`` (anywhere on the line) shows the traceback instead.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from softarm_gym._cli import command_parser, plain, run_command


def _demo(args) -> None:
    """The classical baseline reaches target B from rest on the simulated arm, printing its error."""
    import gymnasium as gym
    import numpy as np

    from softarm_gym.control.classical import ClassicalPolicy
    from softarm_gym.evaluation.suite import target_pose

    env = gym.make("SoftArm-Reach-v0", target=target_pose("B"))
    policy = ClassicalPolicy(env)
    obs, info = env.reset(seed=args.seed)
    print("classical baseline reaching target B from rest (noise on):")
    for step in range(120):
        action, _ = policy.predict(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        if step % 20 == 19:
            print(
                f"  t = {info['time']:4.1f} s   position error {1e3 * info['true_pos_error_m']:6.2f} mm   "
                f"rotation error {np.rad2deg(info['true_rot_error_rad']):5.2f} deg"
            )
    print("success" if info["is_success"] else "not within 5 mm / 3 deg")


def _benchmark(args) -> None:
    """Run one policy on the benchmark suite; write its JSON and CSV."""
    from softarm_gym.evaluation.compare import make_spec
    from softarm_gym.evaluation.report import output_folder
    from softarm_gym.evaluation.suite import PARTS, classical_spec, random_spec, run_suite

    unknown = sorted(set(args.parts) - set(PARTS))
    if unknown:
        raise ValueError(f"--parts: unknown part(s) {unknown}; the suite's parts are {list(PARTS)}")
    if args.policy == "random":
        spec = random_spec(args.control_mode)
    elif args.policy in ("classical", "paper"):  # the tuned stack; the paper's stack as published
        spec = classical_spec(args.control_mode, segment_control="paper" if args.policy == "paper" else "tuned")
    else:  # shipped, a run directory or model, or another of compare's names: its own control mode
        spec = make_spec(args.policy, args.trust_pickle)
    parts = tuple(part for part in args.parts if spec.supports(part))
    if not parts:
        raise ValueError(f"--policy {args.policy}: trained on {spec.trained_on}, it runs none of {args.parts}")
    out = output_folder(args.out)
    result = run_suite(spec, parts=parts, quick=args.quick)
    result.to_json(out / f"{spec.name}.json")
    result.to_csv(out / f"{spec.name}.csv")
    for key, value in result.summary().items():
        print(f"{key:40s} {value:10.4f}")
    print(f"wrote {out}/{spec.name}.json and .csv ({result.wall_time_s:.0f} s)")


def _reproduce(args) -> None:
    """The paper reproduction report: the classical baseline on the whole suite, Table IV side by side
    with the paper, the realism columns and the plots, into one folder."""
    import json
    import time

    from softarm_gym._extras import require

    require("matplotlib", "viz")
    from softarm_gym.evaluation.plots import plot_all
    from softarm_gym.evaluation.report import output_folder, reproduction_report
    from softarm_gym.evaluation.reproduction import nonideality_costs, table_iv_columns
    from softarm_gym.evaluation.suite import classical_spec, run_suite

    out = output_folder(args.out)
    start = time.perf_counter()
    result = run_suite(classical_spec(), quick=args.quick)
    result.to_json(out / "results.json")
    result.to_csv(out / "results.csv")
    realism = {
        "table_iv": table_iv_columns(2 if args.quick else 10),
        "costs": nonideality_costs(1 if args.quick else 3),
    }
    (out / "realism.json").write_text(json.dumps(realism, indent=1))
    figures = plot_all([result], out)
    command = "python -m softarm_gym reproduce --out " + str(args.out) + (" --quick" if args.quick else "")
    path = reproduction_report(result, out, figures, command, realism, time.perf_counter() - start)
    print(path.read_text())
    print(f"wrote {path} ({time.perf_counter() - start:.0f} s)")


def _calibrate(args) -> None:
    """Measure the classical controller's static map (curvature per piston travel, lag) through the
    backend: the simulator, the emulator or the rig; write it to a calibration file."""
    import gymnasium as gym

    from softarm_gym._files import check_writable
    from softarm_gym.control.calibration import CalibrationSettings, calibrate

    check_writable(args.out, "--out")  # before 72 s of arm time, not after
    given = {k: v for k, v in (("settle", args.settle), ("average", args.average)) if v is not None}
    settings = CalibrationSettings(**given)
    if args.port:
        from softarm_gym.hardware.rig import RigBackend, RigConfig

        host, port = args.markers.rsplit(":", 1)
        config = RigConfig.load(args.rig_config) if args.rig_config else None
        with RigBackend(args.port, (host, int(port)), args.rig_calibration, config) as backend:
            cal = calibrate(backend, settings, progress=True)
    else:
        kwargs = {} if args.rig_instance is None else {"rig_instance": args.rig_instance}
        env = gym.make(args.env, **kwargs)
        env.reset(seed=args.seed)  # draws the rig instance of this seed (rig ids)
        cal = calibrate(env, settings, progress=True)
        env.close()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    cal.save(args.out)
    gains = [*cal.gain_agonist, *cal.gain_antagonist]
    print(
        f"gains (1/m)/m: agonists {[round(g, 1) for g in cal.gain_agonist]}, "
        f"antagonists {[round(g, 1) for g in cal.gain_antagonist]} (mean {sum(gains) / len(gains):.1f}); "
        f"lag {cal.lag:.2f} s"
    )
    print(f"wrote {args.out}")


_FORWARDED = (
    ("compare", "softarm_gym.evaluation.compare", "policies compared on the suite (the main job)"),
    ("train", "softarm_gym.training.train", "train a learner (ppo, sac, sac_jax, residual_ppo, ...)"),
    ("sweep", "softarm_gym.training.sweep", "seeds x hyperparameters on Ray"),
    ("leaderboard", "softarm_gym.leaderboard.command", "the learning benchmark with confidence intervals"),
    ("datasets", "softarm_gym.offline.datasets", "Minari datasets of the classical controller"),
    ("bc", "softarm_gym.offline.bc", "behaviour cloning from a Minari dataset"),
    ("speed", "softarm_gym.cli:_speed", "the speed benchmark (--training: the learners against the env)"),
    ("bench", "softarm_gym.cli:_speed", "old name of speed"),
    ("fit-rig", "softarm_gym.evaluation.fit_rig", "fit the rig preset to Table IV"),
    ("excite", "softarm_gym.sysid.commands:excite_main", "log the excitation program (for sysid)"),
    ("sysid", "softarm_gym.sysid.commands:sysid_main", "fit the simulator to logs"),
    ("rig-emulator", "softarm_gym.emulation.emulator", "the jrk/mocap rig emulator"),
    ("mocap-bridge", "softarm_gym.hardware.mocap_bridge", "Vicon, OptiTrack, Qualisys, VRPN, ... to the marker stream"),
)
"""Subcommands whose module parses its own arguments: (name, ``module[:function]``, one-line help)."""


def _subcommand(sub: Any, name: str, run: Any, help: str) -> argparse.ArgumentParser:
    return sub.add_parser(
        name,
        help=help,
        description=plain(run.__doc__),
        prog=f"softarm-gym {name}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def _parser() -> argparse.ArgumentParser:
    from softarm_gym import __version__

    parser = command_parser("softarm-gym", __doc__)
    parser.add_argument("--version", action="version", version=f"softarm-gym {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = _subcommand(sub, "demo", _demo, "classical baseline reaching a target")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(run=_demo)
    p = _subcommand(sub, "benchmark", _benchmark, "one policy on the benchmark suite")
    p.add_argument(
        "--policy",
        default="classical",
        help="classical (the tuned stack), paper (the paper's stack), random, shipped (the packaged policy), "
        "or a run directory / model path (default: classical)",
    )
    p.add_argument(
        "--control-mode",
        choices=["curvature", "piston"],
        default="curvature",
        help="of classical, paper and random (a learned policy has its own)",
    )
    p.add_argument("--parts", nargs="+", default=["p2p", "lpath", "curvature", "random_reach", "random_path"])
    p.add_argument("--quick", action="store_true", help="cut the trial counts (about a minute)")
    p.add_argument("--out", default="results")
    p.add_argument("--trust-pickle", action="store_true", help="allow SB3 zips (they run code when loaded)")
    p.set_defaults(run=_benchmark)
    p = _subcommand(sub, "calibrate", _calibrate, "calibrate the controller's static map (simulator, emulator or rig)")
    p.add_argument("--env", default="SoftArm-Reach-v0", help="env id to calibrate in simulation (e.g. a -Rig-v0 id)")
    p.add_argument("--seed", type=int, default=0, help="reset seed (under realism='rig' it picks the rig instance)")
    p.add_argument("--rig-instance", default=None, help="a rig instance JSON file to calibrate instead")
    p.add_argument("--port", default=None, help="serial port of a rig or emulator: calibrate that instead")
    p.add_argument("--markers", default="127.0.0.1:9870", help="host:port of the marker stream (with --port)")
    p.add_argument("--rig-calibration", default="rig.json", help="the rig's jrk/mocap calibration (with --port)")
    p.add_argument("--rig-config", default=None, help="a JSON object of RigConfig settings (with --port)")
    p.add_argument("--settle", type=float, default=None, help="seconds to hold each level before averaging")
    p.add_argument("--average", type=float, default=None, help="seconds of averaging at each level")
    p.add_argument("--out", default="arm_calibration.json")
    p.set_defaults(run=_calibrate)
    p = _subcommand(sub, "reproduce", _reproduce, "paper reproduction report")
    p.add_argument("--out", default="docs/reproduction")
    p.add_argument("--quick", action="store_true")
    p.set_defaults(run=_reproduce)
    for name, module, what in _FORWARDED:
        p = sub.add_parser(name, help=f"{what} (softarm-gym {name} --help)", add_help=False)
        p.set_defaults(run=None, module=module)
    return parser


def _main(argv: list[str]) -> None:
    parser = _parser()
    args, rest = parser.parse_known_args(argv)
    if args.run is None:
        if args.command == "bench":
            print("softarm-gym bench is the old name of softarm-gym speed", file=sys.stderr)
        _forward(args.module, rest)
        return
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    args.run(args)


def main(argv: list[str] | None = None) -> None:
    """The console entry point: a user's mistake ends in one line and exit code 2 (``--debug``: the
    traceback); a missing optional dependency names the extra to install."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    command = next((a for a in argv if not a.startswith("-")), None)
    run_command(f"softarm-gym {command}" if command else "softarm-gym", lambda: _main(argv), debug)


def _speed(rest: list[str]) -> None:
    """``speed --training`` times the learners (a leaderboard-level module); plain ``speed`` the env."""
    if "--training" in rest:
        from softarm_gym.leaderboard.throughput import main as training_main

        training_main([a for a in rest if a != "--training"])
    else:
        from softarm_gym.evaluation.speed import main as speed_main

        speed_main(rest)


def _forward(module: str, rest: list[str]) -> None:
    import importlib

    name, _, function = module.partition(":")
    code = getattr(importlib.import_module(name), function or "main")(rest)
    if isinstance(code, int) and code:
        sys.exit(code)


if __name__ == "__main__":
    main()
