# expect: yaml:2:1: stages: required key is missing
seed: 3
