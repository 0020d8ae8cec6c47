# Parameters of every node of the brs_t360 graph (ros2 params-file format), as `etiso sim` sets them.
# Use:  ros2 run et_isolation_nodes NAME --ros-args --params-file brs_t360_params.yaml
# filters and bag are paths relative to where the node is started. SI units; fs in Hz.
ground_playback:
  ros__parameters:
    config: brs_t360
    fs: 1024.0
    seed: 0
    source: model
    path: ''
plant_sim:
  ros__parameters:
    config: brs_t360
    fs: 1024.0
hoqi_sensor:
  ros__parameters:
    config: brs_t360
    fs: 1024.0
    seed: 0
t360_sensor:
  ros__parameters:
    config: brs_t360
    fs: 1024.0
    seed: 0
brs_sensor:
  ros__parameters:
    config: brs_t360
    fs: 1024.0
    seed: 0
controller:
  ros__parameters:
    filters: out/brs_t360/filters.json
    sensors: brs_t360
    fs: 1024.0
recorder:
  ros__parameters:
    bag: bags/brs_t360_run
    topics:
    - /ground/motion
    - /platform/motion
    - /sensors/hoqi
    - /sensors/t360
    - /sensors/brs
    - /controller/command
    - /controller/status
