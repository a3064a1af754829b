# expect: nests deeper than 128 levels (after expanding aliases
stages: &s
  - *s
