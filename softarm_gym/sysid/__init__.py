"""System identification: log runs (MCAP), excite the arm, fit the simulator to the logs.

    softarm-gym excite --out run.mcap --env SoftArm-Reach-Rig-v0 --seed 3   # or --port on the rig
    softarm-gym sysid run.mcap --holdout other.mcap --out fitted.json --report report/
    gym.make("SoftArm-Reach-Rig-v0", params="fitted.json")                   # the fitted twin

Needs the ``sysid`` extra (mcap, matplotlib). docs/sysid.md is the walk-through.
"""
