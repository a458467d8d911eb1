# `make compare`'s 20 random draws as a sweep spec: the controller's estimate of l1, l2,
# alpha_s, h, theta, beta_s each off by 10 % (config/controller.yaml's estimate_error) with
# these signs, each draw with its own noise seed. `make compare` reads its draws from this file,
# so `visforce sweep config/sweeps/compare.yaml` gives the numbers of compare's row
# "Theorem 2 (config)" draw for draw. (The signs were drawn once, numpy default_rng(2024),
# rng.choice([-1, 1], 6) per draw.)
sweep:
  name: compare
  task: constrained
  draws: 20
  cases:
    - {seed: 1, params: {controller.estimate_signs: [-1, 1, -1, -1, -1, -1]}}
    - {seed: 2, params: {controller.estimate_signs: [1, 1, 1, 1, -1, -1]}}
    - {seed: 3, params: {controller.estimate_signs: [1, -1, -1, -1, 1, -1]}}
    - {seed: 4, params: {controller.estimate_signs: [-1, -1, -1, 1, 1, 1]}}
    - {seed: 5, params: {controller.estimate_signs: [1, -1, -1, 1, 1, -1]}}
    - {seed: 6, params: {controller.estimate_signs: [-1, -1, -1, 1, 1, 1]}}
    - {seed: 7, params: {controller.estimate_signs: [1, 1, -1, -1, -1, -1]}}
    - {seed: 8, params: {controller.estimate_signs: [1, -1, 1, -1, 1, 1]}}
    - {seed: 9, params: {controller.estimate_signs: [1, -1, -1, -1, 1, 1]}}
    - {seed: 10, params: {controller.estimate_signs: [-1, -1, -1, -1, -1, -1]}}
    - {seed: 11, params: {controller.estimate_signs: [1, -1, 1, -1, -1, 1]}}
    - {seed: 12, params: {controller.estimate_signs: [1, -1, -1, 1, -1, -1]}}
    - {seed: 13, params: {controller.estimate_signs: [-1, -1, -1, 1, -1, 1]}}
    - {seed: 14, params: {controller.estimate_signs: [-1, -1, -1, -1, 1, -1]}}
    - {seed: 15, params: {controller.estimate_signs: [-1, 1, 1, 1, 1, -1]}}
    - {seed: 16, params: {controller.estimate_signs: [-1, 1, -1, -1, -1, 1]}}
    - {seed: 17, params: {controller.estimate_signs: [-1, -1, -1, -1, -1, 1]}}
    - {seed: 18, params: {controller.estimate_signs: [1, -1, 1, -1, 1, -1]}}
    - {seed: 19, params: {controller.estimate_signs: [1, -1, 1, 1, 1, -1]}}
    - {seed: 20, params: {controller.estimate_signs: [-1, -1, 1, -1, 1, 1]}}
