"""``softarm-gym excite`` and ``softarm-gym sysid``."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from softarm_gym._cli import command_parser
from softarm_gym._files import check_writable
from softarm_gym.params import FITTED_FORMAT

__all__ = ["FITTED_FORMAT", "excite_main", "sysid_main", "save_fitted"]


def _rig_env(args: argparse.Namespace) -> Any:
    import gymnasium as gym

    if args.port:
        from softarm_gym.envs.rig import make_rig_env
        from softarm_gym.hardware import RigConfig

        host, port = args.markers.rsplit(":", 1)
        env_id = args.env.replace("-Rig-v", "-v")  # the rig is the real thing: no simulated non-idealities
        config = RigConfig.load(args.rig_config) if args.rig_config else None
        return make_rig_env(
            env_id, args.port, (host, int(port)), args.rig_calibration, config=config, control_mode="piston"
        )
    kwargs: dict[str, Any] = {"control_mode": "piston"}
    if args.rig_instance:
        kwargs["rig_instance"] = args.rig_instance
    return gym.make(args.env, **kwargs)


def excite_main(argv: list[str] | None = None) -> None:
    """Run the excitation program and log it."""
    from softarm_gym._extras import require
    from softarm_gym.sysid.excite import ExcitationSettings, run_excitation

    os.environ.setdefault("MUJOCO_GL", "egl")
    p = command_parser("softarm-gym excite", excite_main.__doc__)
    p.add_argument("--out", required=True, help="the log to write (.mcap)")
    p.add_argument("--duration", type=float, default=60.0, help="s (default 60)")
    p.add_argument("--env", default="SoftArm-Reach-Rig-v0", help="simulated arm (a -Rig-v0 id draws an instance)")
    p.add_argument("--seed", type=int, default=0, help="reset seed (under realism='rig' it picks the instance)")
    p.add_argument("--rig-instance", default=None, help="a rig instance JSON file to excite instead")
    p.add_argument(
        "--program-seed",
        type=int,
        default=0,
        help="frequencies and phases of the all-together part",
    )
    p.add_argument("--max-speed", type=float, default=0.04, help="m/s: the rate limit the program keeps")
    p.add_argument("--port", default=None, help="serial port of a rig or emulator: excite that instead")
    p.add_argument("--markers", default="127.0.0.1:9870", help="host:port of the marker stream (with --port)")
    p.add_argument("--rig-calibration", default="rig.json", help="the rig's jrk/mocap calibration (with --port)")
    p.add_argument("--rig-config", default=None, help="a JSON object of RigConfig settings (with --port)")
    args = p.parse_args(argv)
    require("mcap", "sysid")
    env = _rig_env(args)
    try:
        path = run_excitation(
            env,
            args.out,
            ExcitationSettings(duration=args.duration, max_speed=args.max_speed),
            seed=args.seed,
            program_seed=args.program_seed,
        )
    finally:
        env.close()
    print(f"wrote {path} ({args.duration:.0f} s)")


def save_fitted(path: str | Path, result: Any, params: Any, logs: list[str], holdout: dict[str, Any] | None) -> None:
    """The fitted twin: the SystemParams, the fitted rig instance and the fit's record."""
    data = {"format": FITTED_FORMAT, "params": params.to_dict(), "logs": logs, "holdout": holdout, **result.to_dict()}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(data, indent=1))


def sysid_main(argv: list[str] | None = None) -> None:
    """Fit the simulator to logs; write the fitted twin, its uncertainties and a report."""
    from softarm_gym._extras import require

    p = command_parser("softarm-gym sysid", sysid_main.__doc__)
    p.add_argument("logs", nargs="+", help="logs to fit (.mcap)")
    p.add_argument("--out", required=True, help="the fitted twin (.json): gym.make(id, params=...)")
    p.add_argument("--holdout", default=None, help="a log kept out of the fit, to score the prediction")
    p.add_argument("--report", default=None, help="folder for report.md and its plots")
    p.add_argument("--params", default=None, help="a SystemParams file of the model (default: the package's)")
    p.add_argument("--prior", default=None, help="a rig instance JSON file to start from (default: the preset)")
    p.add_argument("--only", nargs="+", default=None, help="fit only these parameters (the rest at the prior)")
    p.add_argument(
        "--iterations", type=int, default=None, help="Levenberg-Marquardt iterations at most (default: FitSettings')"
    )
    args = p.parse_args(argv)
    require("mcap", "sysid")
    require("mujoco.sysid", "sysid", "optimize")
    check_writable(args.out, "--out")
    if args.report:
        check_writable(args.report, "--report", folder=True)
    from softarm_gym.envs.runlog import read_log
    from softarm_gym.params import SystemParams
    from softarm_gym.realism import RigInstance
    from softarm_gym.sysid.excite import excitation_gaps
    from softarm_gym.sysid.fit import FitSettings, Replay, fit

    params = SystemParams.load(args.params) if args.params else SystemParams()
    prior = RigInstance.load(args.prior) if args.prior else None  # the small files first: seconds, not minutes
    logs = [read_log(path) for path in args.logs]
    gaps = excitation_gaps(logs)
    for gap in gaps:
        print(f"warning: {gap}")
    # verbose=2: mujoco.minimize prints one line an iteration (a fit of a 60 s log takes minutes)
    settings = FitSettings(verbose=2) if args.iterations is None else FitSettings(args.iterations, verbose=2)
    result = fit(logs, prior, params, settings, names=args.only)
    holdout = None
    if args.holdout:
        held = Replay([read_log(args.holdout)], params, 1)
        holdout = {
            "log": args.holdout,
            "tip_rms_m_prior": held.tip_rms(result.prior),
            "tip_rms_m_fitted": held.tip_rms(result.instance),
        }
        print(
            f"held-out tip RMS: prior {holdout['tip_rms_m_prior'] * 1e3:.2f} mm, fitted "
            f"{holdout['tip_rms_m_fitted'] * 1e3:.2f} mm"
        )
    save_fitted(args.out, result, params, list(args.logs), holdout)
    print(f"wrote {args.out}: {result.summary()}")
    if not result.identifiable:
        print(
            "no parameter passed the identifiability test (told within "
            f"{FitSettings().design_within:.0%} by the program's design at the prior, and a robust 95 % interval "
            f"within {FitSettings().claim_within:.0%} of its value at the optimum): "
            + ("see the warnings above" if gaps else "log more of the excitation program, or fit fewer (--only)")
        )
    if args.report:
        require("matplotlib", "viz")
        from softarm_gym.sysid.report import write_report

        print(f"wrote {write_report(Path(args.report), result, logs, params, holdout)}")
