name: smoke
description: CI-sized suite, every method, runs in seconds.
robot: panda
task:
  goal_set: {yaw_samples: 12}
optimizer:
  plugin: goalset_chomp
  params: {n_waypoints: 32, max_iterations: 60}
splits:
  train: {count: 6, seed: 101}
  validation: {count: 3, seed: 202}
  test:
    count: 4
    seed: 303
    target: {x: [0.42, 0.52], y: [-0.25, 0.25]}
experiments:
  - {name: main, train: train, validation: validation, test: test}
methods:
  - {learner: svm}
  - {learner: ioc}
  - {learner: linear_regression}
  - {learner: gaussian_process}
  - {learner: neural_net}
  - {learner: ranking}
  - {learner: random}
  - {learner: nearest_neighbour}
  - {learner: nearest_neighbour_goal}
  - {learner: oracle}
  - {learner: shortest_distance}
  - {learner: cheapest_straight_line}
