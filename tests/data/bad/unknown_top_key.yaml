# expect: yaml:2:1: stage: unknown key (allowed: name, description, seed, defaults, stages)
stage:
  - dt: 1
