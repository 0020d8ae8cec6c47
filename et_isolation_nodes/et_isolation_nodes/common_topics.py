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
/excitation                force_x (N) and/or     plant_sim, with ``--excite``: what was added
                           torque_y (N m)         to the actuators at each sample
/huddle/KIND_I             the KIND's channels    the I-th (0-2) of three KIND sensors side by side,
                                                  with ``--huddle KIND`` (not read by the controller)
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
EXCITATION = "/excitation"
#: The sensors a huddle test can place three of (etiso sim --huddle KIND): KIND -> the sensor node.
HUDDLE_NODES = {"hoqi": "hoqi_sensor", "omnisens": "omnisens_sensor", "t360": "t360_sensor", "brs": "brs_sensor"}
HUDDLE_SIZE = 3


def huddle_topic(kind: str, index: int) -> str:
    """The topic of the ``index``-th of a huddle's three ``kind`` sensors."""
    return f"/huddle/{kind}_{index}"


#: The ROS type of each topic of the graph.
TOPIC_TYPES = {
    **{t: "msgs_schema/msg/SampleBlock" for t in (GROUND, PLATFORM, HOQI, OMNISENS, T360, BRS, COMMAND,
                                                            EXCITATION,
                                                            *(huddle_topic(k, i) for k in HUDDLE_NODES
                                                              for i in range(HUDDLE_SIZE)))},
    STATUS: "msgs_schema/msg/ControllerStatus", STEP: "msgs_schema/msg/Step", RECORDED: "msgs_schema/msg/Step",
}


def sensor_topics(kind: str) -> dict[str, str]:
    """The inertial sensors' topics of a configuration kind: {'x': topic, 'theta': topic}."""
    if kind == "omnisens":
        return {"x": OMNISENS, "theta": OMNISENS}
    if kind == "brs_t360":
        return {"x": T360, "theta": BRS}
    raise ValueError(f"unknown sensor kind {kind!r} (expected omnisens or brs_t360)")
