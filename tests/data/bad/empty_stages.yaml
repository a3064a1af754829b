# expect: stages: expected a non-empty list, got []
stages: []
