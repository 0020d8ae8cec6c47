"""Topic names of the graph (importable without ROS).

Topics (all ``msgs_schema/msg/SampleBlock`` unless noted), SI units:

=========================  =====================  ==========================================
topic                      channels (units)       published by
=========================  =====================  ==========================================
/ground/motion             x (m), theta (rad)     ground_playback
/platform/motion           x (m), theta (rad)     plant_sim: the platform's inertial motion
/sensors/hoqi              x (m), theta (rad)     hoqi_sensor: platform minus ground
/sensors/omnisens          x (m), theta (rad)     omnisens_sensor (OmniSens configuration)
/sensors/t360              x (m)                  t360_sensor (BRS-T360 configuration)
/sensors/brs               theta (rad)            brs_sensor (BRS-T360 configuration)
/controller/command        force_x (N),           controller: applied to the platform
                           torque_y (N m)
/controller/status         ControllerStatus       controller
/sim/step                  Step                   the runner: samples granted up to ``index``
/sim/recorded              Step                   recorder: last index written on every topic
=========================  =====================  ==========================================
"""
from __future__ import annotations

GROUND = "/ground/motion"
PLATFORM = "/platform/motion"
HOQI = "/sensors/hoqi"
OMNISENS = "/sensors/omnisens"
T360 = "/sensors/t360"
BRS = "/sensors/brs"
COMMAND = "/controller/command"
STATUS = "/controller/status"
STEP = "/sim/step"
RECORDED = "/sim/recorded"

#: The ROS type of each topic of the graph.
TOPIC_TYPES = {
    **{t: "msgs_schema/msg/SampleBlock" for t in (GROUND, PLATFORM, HOQI, OMNISENS, T360, BRS, COMMAND)},
    STATUS: "msgs_schema/msg/ControllerStatus", STEP: "msgs_schema/msg/Step", RECORDED: "msgs_schema/msg/Step",
}


def sensor_topics(kind: str) -> dict[str, str]:
    """The inertial sensors' topics of a configuration kind: {'x': topic, 'theta': topic}."""
    if kind == "omnisens":
        return {"x": OMNISENS, "theta": OMNISENS}
    if kind == "brs_t360":
        return {"x": T360, "theta": BRS}
    raise ValueError(f"unknown sensor kind {kind!r} (expected omnisens or brs_t360)")
