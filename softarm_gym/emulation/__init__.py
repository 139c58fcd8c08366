"""The rig without the rig: an emulator that answers the jrk protocol on a pseudo-terminal and sends mocap
datagrams from a simulated arm (:mod:`~softarm_gym.emulation.emulator`), and the serial-latency tool that
measures a control step against it (:mod:`~softarm_gym.emulation.latency`). It sits above both hardware/
and physics/, so that the rig code never holds simulation tools."""
