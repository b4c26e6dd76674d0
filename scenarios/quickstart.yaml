name: quickstart
description: >
  The README's first command: a small version of the paper's main experiment (Fig. 9), every
  learner in both variants and every baseline, about a minute on 2 cores from a cold cache.
robot: panda
task:
  goal_set: {yaw_samples: 16}
optimizer:
  plugin: goalset_chomp
splits:
  train: {count: 24, seed: 1001}
  validation: {count: 8, seed: 1002}
  test:
    # differs from training in start configuration, target pose and clutter
    count: 16
    seed: 1003
    start: {perturbation: 0.3}
    target: {x: [0.42, 0.52], y: [-0.25, 0.25]}
    clutter: {count: [2, 4], size: [0.04, 0.12], distance: [0.1, 0.3]}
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
