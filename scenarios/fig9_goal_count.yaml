name: fig9-goal-count
description: >
  Paper Fig. 9 right: how many goals are worth considering. A finer goal set (20 yaw samples); on
  each test situation a method chooses among n evenly spaced goals, n = 1..20, and the figure
  shows the cost of its choice (the "predicted minimum") beside the true minimum among those n.
robot: panda
task:
  goal_set: {yaw_samples: 20}
optimizer:
  plugin: goalset_chomp
splits:
  train: {count: 40, seed: 9101, start: {perturbation: 0.25}}
  validation: {derive_from: train, count: 15, seed: 9102}
  test:
    count: 40
    seed: 9103
    start: {perturbation: 0.3}
    target: {x: [0.44, 0.52], y: [-0.05, 0.25]}
experiments:
  - name: goal-count
    train: train
    validation: validation
    test: test
    goal_counts: [1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20]
methods:
  - {learner: ioc, variants: [data_efficient]}
  - {learner: gaussian_process, variants: [data_efficient]}
  - {learner: random}
