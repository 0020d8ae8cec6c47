# Parameters of every node of the omnisens graph (ros2 params-file format), as `etiso sim` sets them.
# Use:  ros2 run et_isolation_nodes NAME --ros-args --params-file omnisens_params.yaml
# filters and bag are paths relative to where the node is started. SI units; fs in Hz.
ground_playback:
  ros__parameters:
    config: omnisens
    fs: 1024.0
    seed: 0
    source: model
    path: ''
plant_sim:
  ros__parameters:
    config: omnisens
    fs: 1024.0
hoqi_sensor:
  ros__parameters:
    config: omnisens
    fs: 1024.0
    seed: 0
omnisens_sensor:
  ros__parameters:
    config: omnisens
    fs: 1024.0
    seed: 0
controller:
  ros__parameters:
    filters: out/omnisens/filters.json
    sensors: omnisens
    fs: 1024.0
recorder:
  ros__parameters:
    bag: bags/omnisens_run
    topics:
    - /ground/motion
    - /platform/motion
    - /sensors/hoqi
    - /sensors/omnisens
    - /controller/command
    - /controller/status
