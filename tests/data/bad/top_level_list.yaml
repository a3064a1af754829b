# expect: (top level): expected a mapping, got a sequence
- stages: []
