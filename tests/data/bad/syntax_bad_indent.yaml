# expect: YAML syntax error
stages:
  - dt: 0.01
   duration: 5
