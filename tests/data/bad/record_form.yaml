# expect: stages[1].record: expected full, summary or {type: decimated, every: N} with an integer N from 1 to 1e8, got "every_10"
defaults:
  record: summary
  plant: {type: mass_spring_damper, masses: [{name: m1, m: 1, k: 1, c: 1}]}
  task: {errors: [{state: m1.x}]}
stages:
  - {}
  - {record: every_10}
