"""The speed benchmark command runs end to end (tiny budget; no speed is asserted, only the report)."""

import json
import math
import subprocess
import sys


def test_bench_command_writes_every_figure(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "softarm_gym.evaluation.speed",
            "--steps",
            "60",
            "--repeats",
            "1",
            "--workers",
            "1",
            "2",
            "--num-envs",
            "4",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    assert len(result["envs"]) == 9  # 3 envs x 3 control modes
    for figures in result["envs"].values():
        assert figures["env_steps_per_cpu_s"] > 0 and figures["physics_steps_per_cpu_s"] > 0
        assert figures["overhead"] > 0
    assert {"native, 4 arms, 2 workers", "AsyncVectorEnv, 2 processes"} <= set(result["vector"])
    assert all(v["vs_single_env"] > 0 for v in result["vector"].values())
    assert math.isfinite(result["memory_mib_per_env"])
    assert set(result["rig_step_ratio"]) == {"SoftArm-Curvature-v0", "SoftArm-Reach-v0", "SoftArm-PathTrack-v0"}
    assert all(r > 0 for r in result["rig_step_ratio"].values())
    assert "| SoftArm-Reach-v0/curvature |" in proc.stdout
