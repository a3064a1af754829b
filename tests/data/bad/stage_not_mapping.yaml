# expect: stages[0]: expected a mapping, got "stage1"
stages: [stage1]
