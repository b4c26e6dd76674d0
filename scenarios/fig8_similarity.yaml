name: fig8-similarity
description: >
  Paper §4.2 / Fig. 8, generalisation against train-test similarity: one test family (a fixed start
  and target, 15 clutter configurations) and training splits that are more and more different:
  the same family, clutter changed, target moved about 20 cm, start changed, everything changed
  drastically, and finally a wide variety of very different situations. Neural network and
  Gaussian process against the random baseline; `similarity` is the x axis of the figure.
robot: panda
task:
  goal_set: {yaw_samples: 16}
optimizer:
  plugin: goalset_chomp
splits:
  family:
    count: 15
    seed: 8000
    start: {perturbation: 0.0}
    target: {x: [0.46, 0.46], y: [0.0, 0.0]}
    clutter: {count: [2, 3], distance: [0.1, 0.28]}
  same:                      # the test family itself (train = test, as in the paper's first bar)
    derive_from: family
  clutter_changed:
    derive_from: family
    seed: 8001
    clutter: {count: [1, 3], size: [0.05, 0.12], distance: [0.12, 0.3]}
  target_moved:
    derive_from: clutter_changed
    seed: 8002
    target: {x: [0.5, 0.5], y: [0.18, 0.18]}
  start_changed:
    derive_from: target_moved
    seed: 8003
    start: {nominal: [0.4, -0.3, 0.0, -2.0, 0.0, 1.8, 0.785], perturbation: 0.0}
  all_changed:
    derive_from: family
    seed: 8004
    count: 15
    start: {nominal: [-0.4, -0.6, 0.2, -2.3, 0.0, 1.9, 0.785], perturbation: 0.15}
    target: {x: [0.5, 0.52], y: [-0.25, -0.2]}
    clutter: {count: [1, 2], types: [cylinder], distance: [0.2, 0.3]}
  wide_variety:
    count: 60
    seed: 8005
    start: {perturbation: 0.4}
    target: {x: [0.4, 0.52], y: [-0.25, 0.25]}
    clutter: {count: [1, 3], distance: [0.1, 0.3]}
experiments:
  - {name: same, train: same, test: family, similarity: 0}
  - {name: clutter_changed, train: clutter_changed, test: family, similarity: 1}
  - {name: target_moved, train: target_moved, test: family, similarity: 2}
  - {name: start_changed, train: start_changed, test: family, similarity: 3}
  - {name: all_changed, train: all_changed, test: family, similarity: 4}
  - {name: wide_variety, train: wide_variety, test: family, similarity: 5}
methods:
  - {learner: neural_net, variants: [vanilla]}
  - {learner: gaussian_process, variants: [vanilla]}
  - {learner: random}
  - {learner: oracle}
