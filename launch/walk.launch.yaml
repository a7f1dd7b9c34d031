# The walking graph for `ros2 launch exo_nodes walk.launch.yaml` (the ros2 launch YAML frontend), the same
# nodes and settings as `exo launch` (exo_cli/commands/launch.py) without its report: the planner, the
# brake logic (autostarted), the simulated plant (the clock of the graph) and the energy monitor
# (recording with bag:=DIR). Every node but the plant runs on the plant's /clock. Arguments:
#   ros2 launch exo_nodes walk.launch.yaml steps:=10 sensors:=insole-200 brakes:=em-brake policy:=predictive \
#     bag:=out/walk namespace:=/exo2
# Installed to <prefix>/share/exo_nodes/launch/ by `pip install .`; tests/nodes/test_launch_file.py runs it.
launch:
- arg: {name: steps, default: "0", description: "steps to walk, then the plant stops integrating (0: walk until stopped)"}
- arg: {name: exo, default: "true", description: "with the exoskeleton (false: the biped alone, no brake logic)"}
- arg: {name: sensors, default: "ideal", description: "the plant's insoles and encoders: a shipped profile (ideal, insole-200; config/sensors/)"}
- arg: {name: brakes, default: "ideal", description: "the plant's knee brakes: a shipped profile (ideal, em-brake, slow-brake; config/brakes/)"}
- arg: {name: policy, default: "contact", description: "the brake logic's policy: contact or predictive"}
- arg: {name: debounce, default: "0.002", description: "the brake logic's contact debounce, s (two samples of the simulated 1 kHz insoles)"}
- arg: {name: real_time_factor, default: "1.0", description: "simulated seconds per wall second (max: as fast as possible)"}
- arg: {name: bag, default: "", description: "bag directory the energy monitor records every topic into ('': none)"}
- arg: {name: namespace, default: "/exo", description: "namespace of the nodes and topics (/clock, /diagnostics stay absolute: one graph per ROS domain)"}
- node:
    pkg: exo_nodes
    exec: energy_monitor
    name: energy_monitor
    namespace: "$(var namespace)"
    param:
    - {name: use_sim_time, value: true}
    - {name: bag, value: "$(var bag)"}
- node:
    pkg: exo_nodes
    exec: planner
    name: planner
    namespace: "$(var namespace)"
    param:
    - {name: use_sim_time, value: true}
    - {name: exo, value: "$(var exo)"}
- node:
    pkg: exo_nodes
    exec: brake_logic
    name: brake_logic
    namespace: "$(var namespace)"
    if: "$(var exo)"
    param:
    - {name: use_sim_time, value: true}
    - {name: autostart, value: true}
    - {name: policy, value: "$(var policy)"}
    - {name: debounce, value: "$(var debounce)"}
- node:
    pkg: exo_nodes
    exec: plant
    name: plant
    namespace: "$(var namespace)"
    param:
    - from: "$(find-pkg-share exo_nodes)/config/sensors/$(var sensors).yaml"
    - from: "$(find-pkg-share exo_nodes)/config/brakes/$(var brakes).yaml"
    - {name: exo, value: "$(var exo)"}
    - {name: steps, value: "$(var steps)"}
    - {name: real_time_factor, value: "$(var real_time_factor)"}
    - {name: stand_time, value: 2.0}
    - {name: encoders, value: "$(eval \"'$(var policy)' == 'predictive'\")"}
