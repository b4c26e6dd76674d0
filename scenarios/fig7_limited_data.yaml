name: fig7-limited-data
description: >
  Paper §4.1 / Fig. 7, generalisation from limited data: two training situations (the bottle on
  the table beside a box), a neural network trained on the first three features only, and a test
  situation with the bottle moved far away. Compared with the nearest-neighbour baseline, which
  re-runs the optimizer from the closest training situation's best trajectory.
robot: panda
task:
  goal_set: {yaw_samples: 16}
optimizer:
  plugin: goalset_chomp
features:
  plugins: [{plugin: minimal}]
  columns: [start_goal_distance, goal_obstacle_cost, straight_line_obstacle_cost]
splits:
  train:
    count: 2
    seed: 7001
    start: {perturbation: 0.0}
    target: {x: [0.4, 0.44], y: [-0.2, -0.1]}
    clutter: {count: [1, 1], types: [box], size: [0.08, 0.12], height: [0.2, 0.3], distance: [0.12, 0.16]}
  test:
    count: 1
    seed: 7002
    start: {perturbation: 0.0}
    target: {x: [0.48, 0.52], y: [0.15, 0.22]}
    clutter: {count: [1, 1], types: [box], size: [0.08, 0.12], height: [0.2, 0.3], distance: [0.12, 0.16]}
experiments:
  - {name: limited-data, train: train, test: test}
methods:
  - {learner: neural_net, variants: [vanilla]}
  - {learner: nearest_neighbour}
  - {learner: nearest_neighbour_goal}
  - {learner: random}
  - {learner: oracle}
report: {polar_situation: 0}
