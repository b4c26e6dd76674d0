name: fig9-main
description: >
  The paper's main experiment (Fig. 9 left, §4.3): 90 training situations, a validation split for
  the data-efficient variants' hyper-parameters, and 108 test situations that differ from training
  in all three components (start configuration, target pose, clutter). Every learner in both
  variants and every baseline. Ranges from geometry (docs/design.md §13): the
  targets stand where the Panda reaches at least 75 % of the ring of grasps on an empty table
  (tools/reachability_map.py), the clutter beside the bottle blocks some grasp directions and
  leaves others free. Validation is as large as training, as the paper's protocol needs.
robot: panda
# every split re-drawn from 3 derived seeds (replication 0 = the seeds below); docs/design.md §11
replications: 3
task:
  goal_set: {yaw_samples: 16, grasp_height: 0.0, ik_restarts: 6}
optimizer:
  plugin: goalset_chomp
splits:
  train:
    count: 90
    seed: 9001
    start: {perturbation: 0.25}
    target: {x: [0.40, 0.48], y: [-0.2, 0.1]}
    clutter: {count: [1, 3], types: [box, cylinder], size: [0.04, 0.1], height: [0.1, 0.3],
              distance: [0.1, 0.3], min_clearance: 0.02}
  validation:
    derive_from: train
    count: 90
    seed: 9002
  test:
    count: 108
    seed: 9003
    start: {nominal: [0.3, -0.4, 0.0, -2.1, 0.0, 1.8, 0.785], perturbation: 0.3}
    target: {x: [0.44, 0.52], y: [-0.05, 0.25]}
    clutter: {count: [1, 4], types: [box, cylinder], size: [0.04, 0.12], height: [0.1, 0.35],
              distance: [0.1, 0.32], min_clearance: 0.02}
experiments:
  - {name: main, train: train, validation: validation, test: test}
methods:
  - {learner: svm, variants: [vanilla, data_efficient]}
  - {learner: ioc, variants: [vanilla, data_efficient]}
  - {learner: linear_regression, variants: [vanilla, data_efficient]}
  - {learner: gaussian_process, variants: [vanilla, data_efficient]}
  - {learner: neural_net, variants: [vanilla, data_efficient]}
  - {learner: ranking, variants: [vanilla, data_efficient]}
  - {learner: random}
  - {learner: nearest_neighbour}
  - {learner: nearest_neighbour_goal}
  - {learner: oracle}
  - {learner: shortest_distance}
  - {learner: cheapest_straight_line}
