# expect: stages: expected a non-empty list, got a mapping
stages: {dt: 1}
